# The five-bar of fivebar_frame.urdf (a 6-D loop) with a dyad closed by a 3-D point loop on its
# second distal link: two loops sharing a body, mobility 2.
closed_loop: [['closedloop1_A', 'closedloop1_B'], ['closedloop2_B', 'closedloop2_A']]
type: ['6d', '3D']
name_mot: ['mot1', 'mot2']
