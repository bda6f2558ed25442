// What the coupled loop (src/loop.cpp) needs of a closed chain (the Chain of src/kernel.cpp):
// the state at an independent (q_ind, v_ind) and the joint-space dynamics there. The Chain
// implements this interface; loop.cpp sees nothing else of it.
#pragma once

#include <Eigen/Core>

namespace haptic {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// One state of a closed chain (haptic_pin.kinematics.ChainState): q, v, drift = Sdot v_ind (nv),
// S (nv, n_ind), the task Jacobian J (n_task, n_ind), Jdot v (n_task), the tool point in world [m]
// and the tool -> world rotation. The chain sizes the buffers.
struct ChainState {
  Eigen::VectorXd q, v, drift, jdv;
  RowMatrix S, jac;
  Eigen::Vector3d position;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rotation;
};

class ChainApi {
 public:
  virtual ~ChainApi() = default;
  virtual int api_nv() const = 0;
  virtual int api_n_ind() const = 0;
  virtual int api_n_task() const = 0;
  // ClosedChain.state(q_ind, v_ind, jacobian_dot_v): the loop closed from the warm start (which
  // moves to the new closure); false when it cannot close (the chain's failure() says why).
  virtual bool api_state(const double *q_ind, const double *v_ind, bool jacobian_dot_v, ChainState &st) = 0;
  // dynamics.mass_and_bias, in two: M_ind = S^T M S (n_ind, n_ind), h_ind = S^T rnea(q, v, drift) (n_ind).
  virtual void api_mass(const ChainState &st, Eigen::MatrixXd &M_ind) = 0;
  virtual void api_bias(const ChainState &st, Eigen::VectorXd &h_ind) = 0;
  // dynamics.inverse_dynamics: S^T rnea(q, v, S a_ind + drift) (n_ind).
  virtual void api_inverse_dynamics(const ChainState &st, const Eigen::VectorXd &a_ind, Eigen::VectorXd &tau) = 0;
  // ClosedChain.independent_coordinates(st.q): q_ind of the state's q (n_ind), a continuous
  // joint's angle unwrapped to the turn nearest the last closure's.
  virtual void api_independent(const ChainState &st, Eigen::VectorXd &q_ind) const = 0;
};

}  // namespace haptic
