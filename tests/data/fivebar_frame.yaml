# A planar five-bar closed by a 6-D frame loop, in Gepetto's example-parallel-robots convention.
closed_loop: [['closedloop1_A', 'closedloop1_B']]
type: ['6d']
name_mot: ['mot1', 'mot2']
joint_name: []
joint_type: []
