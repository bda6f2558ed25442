// haptic_pin._kernel: the closed-chain kinematics and dynamics of haptic_pin.kinematics /
// haptic_pin.dynamics (and the inverse kinematics' Newton of haptic_pin.mechanism) in C++
// (Pinocchio), one state or a stack of N states. The Python code stays the reference: every
// function here follows one there (named in its comment) and is tested against it.
//
// The Python wrapper (haptic_pin/_kernel_chain.py) checks every input and allocates every output
// (C-contiguous float64 arrays); the functions here fill them. They check only what keeps them
// from crashing (array sizes) and report a loop that cannot close as a status code with the
// reason, residual and iteration count, which the wrapper raises as LoopClosureError. The
// exceptions are the one-call dynamics from q_ind (the calls of a control tick): they check their
// inputs themselves and return new arrays (see "the one-call entries' boundary").
//
// Arrays are row-major (numpy); Eigen matrices here are column-major, so every 2-D output is
// written through a row-major Map.

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/constraints.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <pinocchio/spatial/act-on-set.hpp>
#include <pinocchio/spatial/explog.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

// The one-call entries' boundary (below): NumPy's C API, initialised in NB_MODULE (_import_array).
// Its function table is static to this translation unit: no other file of the module may use the
// C API without PY_ARRAY_UNIQUE_SYMBOL / NO_IMPORT_ARRAY (it would read an uninitialised table).
// Built against NumPy 2's headers for NumPy >= 1.23 at run time (the package requires >= 1.24).
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#define NPY_TARGET_VERSION NPY_1_23_API_VERSION
#include <numpy/arrayobject.h>

#include "chain_api.hpp"

namespace nb = nanobind;
namespace pin = pinocchio;

using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MapRow = Eigen::Map<RowMat>;
using CMapRow = Eigen::Map<const RowMat>;
using MapVec = Eigen::Map<VectorXd>;
using CMapVec = Eigen::Map<const VectorXd>;

using Arr = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

namespace {

// The task rows (haptic_pin.taskspace): v_task = P [pdot in world; omega in LOCAL], P (n_task, 6).

// Status 4: an input of a checked entry point has the wrong size or a NaN/inf (the Python wrapper
// then runs its full input checks, which raise the InputError).
constexpr int BAD_INPUT = 4;

// ---- the one-call entries' boundary (inverse/forward/task dynamics from q_ind: the calls of a
// 1 kHz control tick). nanobind takes a numpy argument through DLPack (a capsule each, ~0.12 us)
// and returns an array through numpy.asarray; here an argument is read in place through NumPy's
// C API and the results are new arrays made by it (PyArray_SimpleNew). task_dynamics along a 1 kHz
// path went from 6.6 to 4.6 us (benchmarks/bench_kernel.py, with -O3): its six DLPack arguments
// cost 0.7 us and the wrapper's four np.empty 0.6 us; the bare call is now 0.05 us.

// The data of x when it is a numpy float64 vector of n finite values, aligned, native byte order,
// contiguous (read-only is fine); else nullptr, None included (the wrapper then checks and
// converts, and calls again).
const double *vector_in(nb::handle x, npy_intp n) {
  PyObject *o = x.ptr();
  if (!PyArray_Check(o)) return nullptr;
  auto *a = reinterpret_cast<PyArrayObject *>(o);
  if (PyArray_TYPE(a) != NPY_DOUBLE || PyArray_NDIM(a) != 1 || PyArray_DIM(a, 0) != n ||
      !PyArray_ISCARRAY_RO(a))
    return nullptr;
  const auto *p = static_cast<const double *>(PyArray_DATA(a));
  for (npy_intp i = 0; i < n; ++i)
    if (!std::isfinite(p[i])) return nullptr;
  return p;
}

// A new C-contiguous float64 array of shape (rows,) (cols < 0) or (rows, cols), uninitialised.
nb::object array_out(npy_intp rows, npy_intp cols = -1) {
  npy_intp dims[2] = {rows, cols};
  PyObject *a = PyArray_SimpleNew(cols < 0 ? 1 : 2, dims, NPY_DOUBLE);
  if (!a) throw nb::python_error();
  return nb::steal(a);
}

double *data_of(const nb::object &a) {
  return static_cast<double *>(PyArray_DATA(reinterpret_cast<PyArrayObject *>(a.ptr())));
}

void need(size_t got, size_t expected, const char *name) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(expected) +
                                " entries, got " + std::to_string(got));
}

// One loop (haptic_pin.model.PointLoop / FrameLoop / HingeLoop): kind 0, a point loop (3 rows:
// the origins coincide, Pinocchio's point anchor); kind 1, a frame loop (6 rows: r = log6(aMb),
// J = Jlog6(aMb) (J_b - bXa J_a) with LOCAL frame Jacobians); kind 2, a hinge loop (5 rows: the
// origins coincide, and the axis u keeps its direction: N aRb u = 0, basis = (n1, n2, u) as rows).
// Its rows start at `offset` of the stacked rows.
struct Loop {
  int kind;
  pin::JointIndex j1, j2;
  pin::SE3 m1, m2;                        // placements of side a in joint j1, side b in joint j2
  Eigen::Matrix<double, 6, 6> x1_inv, x2_inv;  // action matrices of m1^-1, m2^-1
  pin::PointAnchorConstraintModel model;  // (used by point loops)
  pin::PointAnchorConstraintData data;
  Eigen::Index offset, size;
  Eigen::Matrix3d basis;  // (hinge loops)
};

// A joint model of the kernel's model builder (the tree given joint by joint, when it is not the
// URDF's: haptic_pin.model.replace_joints), by Pinocchio's short name.
pin::JointModel joint_of_type(const std::string &type, const Eigen::Vector3d &axis) {
  if (type == "JointModelRX") return pin::JointModelRX();
  if (type == "JointModelRY") return pin::JointModelRY();
  if (type == "JointModelRZ") return pin::JointModelRZ();
  if (type == "JointModelRevoluteUnaligned") return pin::JointModelRevoluteUnaligned(axis);
  if (type == "JointModelRUBX") return pin::JointModelRUBX();
  if (type == "JointModelRUBY") return pin::JointModelRUBY();
  if (type == "JointModelRUBZ") return pin::JointModelRUBZ();
  if (type == "JointModelRevoluteUnboundedUnaligned") return pin::JointModelRevoluteUnboundedUnaligned(axis);
  if (type == "JointModelPX") return pin::JointModelPX();
  if (type == "JointModelPY") return pin::JointModelPY();
  if (type == "JointModelPZ") return pin::JointModelPZ();
  if (type == "JointModelPrismaticUnaligned") return pin::JointModelPrismaticUnaligned(axis);
  if (type == "JointModelSpherical") return pin::JointModelSpherical();
  if (type == "JointModelSphericalZYX") return pin::JointModelSphericalZYX();
  if (type == "JointModelFreeFlyer") return pin::JointModelFreeFlyer();
  if (type == "JointModelPlanar") return pin::JointModelPlanar();
  if (type == "JointModelTranslation") return pin::JointModelTranslation();
  throw std::invalid_argument("joint type " + type + " is not one the kernel's model builder makes");
}

// What went wrong in the last call that returned a non-zero status.
struct Failure {
  std::string reason;
  double residual = 0.0;
  int iterations = 0;
  int kind = 0;  // 0: cannot close or singular; 1: closed in the other assembly mode
};

class Chain : public haptic::ChainApi {
 public:
  // The tree: parsed from urdf_xml, or (urdf_xml empty) built from joints (Pinocchio short name,
  // parent joint, placement in the parent (4x4), name, axis of an unaligned joint) and frames
  // (name, parent joint, parent frame, placement (4x4), Pinocchio's FrameType), in model order.
  Chain(const std::string &urdf_xml, const std::vector<std::tuple<std::string, int, CArr, std::string, CArr>> &joints,
        const std::vector<std::tuple<std::string, int, int, CArr, int>> &frames, CArr gravity, CArr armature,
        CArr inertias, const std::vector<std::tuple<int, int, CArr, int, CArr, CArr>> &loops, CArr rows,
        const std::vector<int> &idx_ind, int tool_frame, CArr task_rows, CArr q_warm, double tolerance,
        int max_iterations)
      : tol_(tolerance), max_it_(max_iterations) {
    if (!urdf_xml.empty()) {
      pin::urdf::buildModelFromXML(urdf_xml, model_);
    } else {
      for (const auto &[type, parent, placement, name, axis] : joints) {
        need(placement.size(), 16, "joint placement");
        need(axis.size(), 3, "joint axis");
        if (parent < 0 || parent >= int(model_.njoints)) throw std::invalid_argument("joint parent out of range");
        const Eigen::Matrix4d h = CMapRow(placement.data(), 4, 4);
        model_.addJoint(pin::JointIndex(parent), joint_of_type(type, Eigen::Vector3d(axis.data()[0], axis.data()[1], axis.data()[2])),
                        pin::SE3(h), name);
      }
      for (const auto &[name, parent_joint, parent_frame, placement, type] : frames) {
        need(placement.size(), 16, "frame placement");
        if (parent_joint < 0 || parent_joint >= int(model_.njoints)) throw std::invalid_argument("frame parent out of range");
        // (a reduced model's parent frame may come later in the list: it places nothing, the
        // parent joint and the placement do)
        const int parent = parent_frame >= 0 && parent_frame < int(model_.nframes) ? parent_frame : 0;
        const Eigen::Matrix4d h = CMapRow(placement.data(), 4, 4);
        model_.addFrame(pin::Frame(name, pin::JointIndex(parent_joint), pin::FrameIndex(parent), pin::SE3(h),
                                   pin::FrameType(type)),
                        false);
      }
    }
    nv_ = model_.nv;
    nq_ = model_.nq;
    vector_ = nq_ == nv_;
    need(gravity.size(), 6, "gravity");
    need(armature.size(), size_t(nv_), "armature");
    need(inertias.size(), size_t(13 * (model_.njoints - 1)), "inertias");
    need(q_warm.size(), size_t(model_.nq), "q_warm");
    if (tool_frame < 0 || tool_frame >= int(model_.nframes)) throw std::invalid_argument("tool frame out of range");
    const double *g = gravity.data();
    model_.gravity = pin::Motion(Eigen::Vector3d(g[0], g[1], g[2]), Eigen::Vector3d(g[3], g[4], g[5]));
    model_.armature = CMapVec(armature.data(), nv_);
    for (pin::JointIndex i = 1; i < pin::JointIndex(model_.njoints); ++i) {
      const double *p = inertias.data() + 13 * (i - 1);  // mass, lever (3), inertia (3x3 row-major)
      Eigen::Matrix3d rot = CMapRow(p + 4, 3, 3);
      model_.inertias[i] = pin::Inertia(p[0], Eigen::Vector3d(p[1], p[2], p[3]), rot);
    }
    tool_ = pin::FrameIndex(tool_frame);
    if (task_rows.ndim() != 2 || task_rows.shape(1) != 6 || task_rows.shape(0) < 1)
      throw std::invalid_argument("task rows must be (n_task, 6)");
    n_task_ = int(task_rows.shape(0));
    task_p_ = CMapRow(task_rows.data(), n_task_, 6);
    Eigen::Index n_rows = 0;
    for (const auto &[kind, j1, m1, j2, m2, basis] : loops) {
      need(m1.size(), 16, "placement");
      need(m2.size(), 16, "placement");
      need(basis.size(), 9, "hinge basis");
      if (kind != 0 && kind != 1 && kind != 2)
        throw std::invalid_argument("loop kind must be 0 (point), 1 (frame) or 2 (hinge)");
      Eigen::Matrix4d h1 = CMapRow(m1.data(), 4, 4), h2 = CMapRow(m2.data(), 4, 4);
      if (j1 < 0 || j1 >= int(model_.njoints) || j2 < 0 || j2 >= int(model_.njoints))
        throw std::invalid_argument("loop joint out of range");
      const pin::SE3 s1(h1), s2(h2);
      pin::PointAnchorConstraintModel cm(model_, pin::JointIndex(j1), s1, pin::JointIndex(j2), s2);
      const Eigen::Index size = kind == 0 ? 3 : kind == 1 ? 6 : 5;
      Loop loop{kind, pin::JointIndex(j1), pin::JointIndex(j2), s1, s2, s1.inverse().toActionMatrix(),
                s2.inverse().toActionMatrix(), cm, cm.createData(), n_rows, size,
                Eigen::Matrix3d(CMapRow(basis.data(), 3, 3))};
      n_rows += size;
      loops_.push_back(std::move(loop));
    }
    // the rows kept of the stacked rows (haptic_pin.model.constraint_rows): (n_rows, n_c)
    if (rows.ndim() != 2 || Eigen::Index(rows.shape(0)) != n_rows) throw std::invalid_argument("rows must be (n_rows, n_c)");
    n_c_ = Eigen::Index(rows.shape(1));
    rows_t_ = n_c_ ? MatrixXd(CMapRow(rows.data(), n_rows, n_c_).transpose()) : MatrixXd::Zero(0, n_rows);
    // a selection of the stacked rows (each kept row a coordinate row) is applied by indexing
    for (Eigen::Index i = 0; i < n_c_; ++i) {
      Eigen::Index at = -1;
      bool unit = true;
      for (Eigen::Index k = 0; k < n_rows && unit; ++k) {
        const double x = rows_t_(i, k);
        if (x == 1.0 && at < 0) at = k;
        else if (x != 0.0) unit = false;
      }
      if (!unit || at < 0) {
        selection_.clear();
        break;
      }
      selection_.push_back(at);
    }
    full_r_ = VectorXd::Zero(n_rows);
    full_j_ = MatrixXd::Zero(n_rows, nv_);
    full_d_ = VectorXd::Zero(n_rows);
    std::vector<bool> is_ind(nv_, false);
    for (int i : idx_ind) {
      if (i < 0 || i >= nv_ || is_ind[i]) throw std::invalid_argument("bad independent index");
      is_ind[i] = true;
    }
    idx_ind_ = idx_ind;
    for (int i = 0; i < nv_; ++i)
      if (!is_ind[i]) idx_pas_.push_back(i);
    n_ind_ = int(idx_ind_.size());
    n_pas_ = int(idx_pas_.size());
    // each independent joint's configuration index (its cos for a continuous joint: nq 2, nv 1)
    idx_ind_q_.assign(n_ind_, -1);
    circle_.assign(n_ind_, false);
    for (pin::JointIndex j = 1; j < pin::JointIndex(model_.njoints); ++j)
      for (int i = 0; i < n_ind_; ++i)
        if (model_.joints[j].idx_v() == idx_ind_[i]) {
          if (model_.joints[j].nv() != 1) throw std::invalid_argument("an independent joint must have one dof");
          idx_ind_q_[i] = model_.joints[j].idx_q();
          circle_[i] = model_.joints[j].nq() == 2;
        }
    dv_ = VectorXd::Zero(nv_);
    // the passive coordinates' configuration indices, when every passive joint is a vector joint
    // (then a step on them is q[pas] += dq even where an independent joint is continuous)
    pas_vector_ = true;
    idx_pas_q_.assign(n_pas_, 0);
    for (pin::JointIndex j = 1; j < pin::JointIndex(model_.njoints); ++j) {
      const auto &joint = model_.joints[j];
      for (int k = 0; k < n_pas_; ++k) {
        if (idx_pas_[k] < joint.idx_v() || idx_pas_[k] >= joint.idx_v() + joint.nv()) continue;
        if (joint.nq() != joint.nv()) pas_vector_ = false;
        idx_pas_q_[k] = joint.idx_q() + (idx_pas_[k] - joint.idx_v());
      }
    }
    if (n_pas_ != n_c_) throw std::invalid_argument("the loops' rows do not match the passive joints");
    data_ = pin::Data(model_);
    residual_ = VectorXd::Zero(n_c_);
    jac_c_ = MatrixXd::Zero(n_c_, nv_);
    jac_loop_ = MatrixXd::Zero(3, nv_);
    jac_joint_ = pin::Data::Matrix6x::Zero(6, nv_);
    jac_a6_ = pin::Data::Matrix6x::Zero(6, nv_);
    jac_b6_ = pin::Data::Matrix6x::Zero(6, nv_);
    q_warm_ = CMapVec(q_warm.data(), nq_);
    q_seed_ = q_warm_;
    q_warm_ind_ = VectorXd::Zero(n_ind_);
    independent_of(q_warm_, q_warm_ind_);
    s_pas_ = MatrixXd::Zero(n_pas_, n_ind_);
    neg_jp_inv_ = MatrixXd::Zero(n_pas_, n_pas_);
    jac_world_ = pin::Data::Matrix6x::Zero(6, nv_);
    jac_local_ = pin::Data::Matrix6x::Zero(6, nv_);
    zeros_ = VectorXd::Zero(nv_);
    // work buffers (no allocation on the per-state paths)
    block_ = MatrixXd::Zero(n_pas_, n_pas_);
    eye_pas_ = MatrixXd::Identity(n_pas_, n_pas_);
    neg_inv_candidate_ = MatrixXd::Zero(n_pas_, n_pas_);
    lu_ = Eigen::PartialPivLU<MatrixXd>(n_pas_);
    jac_ind_ = MatrixXd::Zero(n_c_, n_ind_);
    step_ = VectorXd::Zero(n_pas_);
    shift_ = VectorXd::Zero(n_pas_);
    jdot_v_ = VectorXd::Zero(n_c_);
    dq_ind_ = VectorXd::Zero(n_ind_);
    first_ = q_warm_;
    qc_ = q_warm_;
    a_ = VectorXd::Zero(nv_);
    kin_q_ = kin_v_ = VectorXd::Zero(nv_);  // (sized here: a state's first pass allocates nothing)
    jac_tree_ = MatrixXd::Zero(n_task_, nv_);
    jac_six_ = MatrixXd::Zero(6, nv_);
    st_ = MatrixXd::Zero(n_ind_, nv_);
    y_ = MatrixXd::Zero(n_task_, nv_);
    ym_ = MatrixXd::Zero(n_task_, nv_);
    jt_ = MatrixXd::Zero(n_task_, n_task_);
    task_lu_ = Eigen::PartialPivLU<MatrixXd>(n_task_);
    jdv_ = VectorXd::Zero(n_task_);
    ms_ = MatrixXd::Zero(nv_, n_ind_);
    m_ind_ = half_ = jt_inv_ = MatrixXd::Zero(n_ind_, n_ind_);
    g_ind_ = h_ind_ = VectorXd::Zero(n_ind_);
    g_pass_ = VectorXd::Zero(nv_);
    setup_passes();
  }

  // ---------------------------------------------------------------- sizes and warm start
  int nv() const { return nv_; }
  int n_ind() const { return n_ind_; }
  int n_constraints() const { return n_c_; }
  int n_task() const { return n_task_; }
  int njoints() const { return int(model_.njoints); }
  const Failure &failure() const { return failure_; }

  std::tuple<VectorXd, MatrixXd, MatrixXd, double, bool, VectorXd> get_warm() const {
    return {q_warm_, s_pas_, neg_jp_inv_, mode_sign_, has_home_, has_home_ ? q_home_ : VectorXd(VectorXd::Zero(nq_))};
  }
  // The last closure's q_ind (a continuous joint's angle unwrapped).
  const VectorXd &warm_ind() const { return q_warm_ind_; }
  void set_warm(CArr q, CArr s_pas, CArr neg_inv, double mode, bool has_home, CArr home) {
    need(q.size(), nq_, "q");
    need(s_pas.size(), size_t(n_pas_ * n_ind_), "s_pas");
    need(neg_inv.size(), size_t(n_pas_ * n_pas_), "neg_inv");
    need(home.size(), nq_, "home");
    q_warm_ = CMapVec(q.data(), nq_);
    independent_of(q_warm_, q_warm_ind_);
    s_pas_ = CMapRow(s_pas.data(), n_pas_, n_ind_);
    neg_jp_inv_ = CMapRow(neg_inv.data(), n_pas_, n_pas_);
    mode_sign_ = mode;
    has_home_ = has_home;
    if (has_home) q_home_ = CMapVec(home.data(), nq_);
  }
  // The warm start q (nv) and dq_pas/dq_ind there (n_pas, n_ind) into the caller's arrays.
  void warm_start(Arr q, Arr s_pas) const {
    need(q.size(), nq_, "q");
    need(s_pas.size(), size_t(n_pas_ * n_ind_), "s_pas");
    MapVec(q.data(), nq_) = q_warm_;
    MapRow(s_pas.data(), n_pas_, n_ind_) = s_pas_;
  }
  void set_home(CArr q) {
    need(q.size(), nq_, "q");
    q_home_ = CMapVec(q.data(), nq_);
    has_home_ = true;
  }

  // ---------------------------------------------------------------- loop closure
  // status 0: closed; 1: failed (see failure()).
  int close(CArr q_ind, Arr q_out) {
    need(q_ind.size(), n_ind_, "q_ind");
    need(q_out.size(), nq_, "q");
    if (!close_warm(CMapVec(q_ind.data(), n_ind_), qc_)) return 1;
    MapVec(q_out.data(), nq_) = qc_;
    return 0;
  }

  // close(q_ind, q_guess): from the guess (an assembly-mode failure there is final), then home, seed.
  int close_guess(CArr q_ind, CArr q_guess, Arr q_out) {
    need(q_ind.size(), n_ind_, "q_ind");
    need(q_guess.size(), nq_, "q_guess");
    need(q_out.size(), nq_, "q");
    VectorXd q, first = CMapVec(q_guess.data(), nq_);
    if (!close_from(CMapVec(q_ind.data(), n_ind_), first, q, true)) return 1;
    MapVec(q_out.data(), nq_) = q;
    return 0;
  }

  // Newton on [loop residual; P_lin p + P_ang log3(R_target^T R) - target] over the whole q (the
  // inverse kinematics' Mechanism._solve_pose; target: the translation coordinates, 0 on the
  // rotation rows): 0 converged (q_out, not wrapped), 1 failed.
  int solve_pose(CArr target, CArr target_rotation, CArr q_start, double tolerance, int max_iterations,
                 Arr q_out) {
    need(target.size(), n_task_, "target");
    need(target_rotation.size(), 9, "target_rotation");
    need(q_start.size(), nq_, "q_start");
    need(q_out.size(), nq_, "q");
    const VectorXd x = CMapVec(target.data(), n_task_);
    const Eigen::Matrix3d r_target = CMapRow(target_rotation.data(), 3, 3);
    VectorXd q(nq_);
    if (!pose_newton(x, r_target, CMapVec(q_start.data(), nq_), tolerance, max_iterations, q)) return 1;
    MapVec(q_out.data(), nq_) = q;
    return 0;
  }

  // The inverse kinematics along a session (Session.joint_trajectory with
  // Mechanism.closed_inverse_kinematics): per pose (its translation targets, shape (n_task,),
  // and the ZYX angles of its tool orientation, angles (N, 3)), from the
  // warm start moved along the loop to the guess extrapolated from the last three solutions,
  // then from home; wrapped, inside the limits, assembly mode checked, adopted. Returns the
  // number of samples done: fewer than N when a sample needs the Python path (which then
  // reports the failure with its message).
  int ik_along(CArr poses, CArr angles, CArr lower, CArr upper, CArr wrap_lower,
               nb::ndarray<const bool, nb::c_contig> revolute, double tolerance, int max_iterations, Arr q_ind_out,
               Arr q_out) {
    if (!vector_) return 0;  // (on a configuration space that is not a vector: the Python path, pose by pose)
    const size_t n = poses.ndim() ? poses.shape(0) : 0;
    need(poses.size(), n * n_task_, "poses");
    need(angles.size(), n * 3, "angles");
    need(lower.size(), n_ind_, "lower");
    need(upper.size(), n_ind_, "upper");
    need(wrap_lower.size(), nv_, "wrap_lower");
    need(revolute.size(), nv_, "revolute");
    need(q_ind_out.size(), n * n_ind_, "q_ind");
    need(q_out.size(), n * nv_, "q");
    if (n_ind_ != n_task_) throw std::invalid_argument("the inverse kinematics needs n_task independent joints");
    MapRow qi_all(q_ind_out.data(), n, n_ind_), q_all(q_out.data(), n, nv_);
    VectorXd guess(n_ind_), start(nv_), q(nv_);
    const double two_pi = 2.0 * M_PI;
    for (size_t k = 0; k < n; ++k) {
      const VectorXd xy = CMapVec(poses.data() + k * n_task_, n_task_);
      const double *angle = angles.data() + 3 * k;
      const Eigen::Matrix3d target = rotation_zyx(angle[0], angle[1], angle[2]);
      const bool has_guess = k >= 1;  // (the last solution at k = 1)
      if (k >= 3)
        guess = 3.0 * (qi_all.row(k - 1) - qi_all.row(k - 2)).transpose() + qi_all.row(k - 3).transpose();
      else if (k == 2)
        guess = 2.0 * qi_all.row(1).transpose() - qi_all.row(0).transpose();
      else if (k == 1)
        guess = qi_all.row(0).transpose();
      start = q_warm_;
      if (has_guess) {
        if (n_pas_) {
          for (int i = 0; i < n_ind_; ++i) dq_ind_[i] = guess[i] - start[idx_ind_[i]];
          shift_.noalias() = s_pas_ * dq_ind_;
          for (int j = 0; j < n_pas_; ++j) start[idx_pas_[j]] += shift_[j];
        }
        for (int i = 0; i < n_ind_; ++i) start[idx_ind_[i]] = guess[i];
      }
      bool done = false;
      for (int attempt = 0; attempt < 2 && !done; ++attempt) {
        if (attempt == 1) {
          if (!has_home_) break;
          start = q_home_;
        }
        if (!pose_newton(xy, target, start, tolerance, max_iterations, q)) break;  // Python reports it
        for (int i = 0; i < nv_; ++i) {  // ClosedChain.wrap
          if (!revolute.data()[i]) continue;
          const double offset = q[i] - wrap_lower.data()[i];
          if (offset < 0.0 || offset >= two_pi) {  // np.mod: fmod, moved into [0, 2 pi)
            double m = std::fmod(offset, two_pi);
            if (m < 0.0) m += two_pi;
            q[i] = wrap_lower.data()[i] + m;
          }
        }
        bool inside = true;
        for (int i = 0; i < n_ind_; ++i) {
          const double value = q[idx_ind_[i]];
          inside = inside && value >= lower.data()[i] && value <= upper.data()[i];
        }
        done = inside;
      }
      if (!done) return int(k);
      // adopt: the constraints at q, the mode check, the warm start
      update_constraints(q);
      if (n_c_) {
        double det;
        const bool ok = neg_inv_det(det);
        if (!accept(ok, det, residual_.norm(), 0)) return int(k);
      }
      accept_warm(q);
      q_all.row(k) = q.transpose();
      for (int i = 0; i < n_ind_; ++i) qi_all(k, i) = q[idx_ind_[i]];
    }
    return int(n);
  }

  // Take q (closed) as the last closure: check its mode, keep it as the warm start.
  int adopt(CArr q_in) {
    need(q_in.size(), nq_, "q");
    VectorXd q = CMapVec(q_in.data(), nq_);
    update_constraints(q);
    if (n_c_) {
      double det;
      bool ok = neg_inv_det(det);
      if (!accept(ok, det, residual_.norm(), 0)) return 1;
    }
    accept_warm(q);
    return 0;
  }

  // ---------------------------------------------------------------- one state
  // Close, then S, Sdot v_ind (and with want_task the tool pose, J and, with want_jdv, Jdot v).
  int state(CArr q_ind, CArr v_ind, Arr q, Arr v, Arr S, Arr drift, Arr jac, Arr jdv, Arr pos, Arr rot,
            bool want_task, bool want_jdv) {
    need(q_ind.size(), n_ind_, "q_ind");
    need(v_ind.size(), n_ind_, "v_ind");
    need(q.size(), nq_, "q");
    need(v.size(), nv_, "v");
    need(S.size(), size_t(nv_ * n_ind_), "S");
    need(drift.size(), nv_, "drift");
    if (want_task) {
      need(jac.size(), size_t(n_task_ * n_ind_), "jacobian");
      need(pos.size(), 3, "position");
      need(rot.size(), 9, "rotation");
      if (want_jdv) need(jdv.size(), n_task_, "jacobian_dot_v");
    }
    VectorXd &qc = qc_;
    if (!close_warm(CMapVec(q_ind.data(), n_ind_), qc)) return 1;
    fill_state(qc, CMapVec(v_ind.data(), n_ind_), q.data(), v.data(), S.data(), drift.data(),
               want_task ? jac.data() : nullptr, want_task && want_jdv ? jdv.data() : nullptr,
               want_task ? pos.data() : nullptr, want_task ? rot.data() : nullptr);
    return 0;
  }

  // ---------------------------------------------------------------- N states
  // Without a guess (use_guess false): sample after sample, warm-started. With one: each sample's
  // Newton from its guess, then the mode check; the last sample becomes the warm start.
  int states(CArr q_ind, CArr v_ind, CArr q_guess, bool use_guess, Arr q, Arr v, Arr S, Arr drift, Arr jac,
             Arr pos, Arr rot) {
    const size_t n = q_ind.ndim() ? q_ind.shape(0) : 0;
    need(q_ind.size(), n * n_ind_, "q_ind");
    need(v_ind.size(), n * n_ind_, "v_ind");
    if (use_guess) need(q_guess.size(), n * nq_, "q_guess");
    need(q.size(), n * nq_, "q");
    need(v.size(), n * nv_, "v");
    need(S.size(), n * nv_ * n_ind_, "S");
    need(drift.size(), n * nv_, "drift");
    need(jac.size(), n * n_task_ * n_ind_, "jacobian");
    need(pos.size(), n * 3, "position");
    need(rot.size(), n * 9, "rotation");
    if (n == 0) return 0;
    VectorXd qc;
    const double mode_before = mode_sign_;
    double mode_stack = mode_sign_;
    for (size_t k = 0; k < n; ++k) {
      CMapVec qi(q_ind.data() + k * n_ind_, n_ind_);
      if (!use_guess) {
        if (!close_warm(qi, qc)) {
          failure_.reason += " at sample " + std::to_string(k);
          return 1;
        }
      } else {
        double det = 1.0;
        int iters = 0;
        if (!newton(qi, CMapVec(q_guess.data() + k * nq_, nq_), qc, det, iters, true)) {
          failure_.reason += " at sample " + std::to_string(k);
          return 1;
        }
        if (n_pas_) {
          if (mode_stack == 0.0) mode_stack = std::copysign(1.0, det);
          const bool singular = std::abs(det) < 1e-12;
          if (singular || std::copysign(1.0, det) != mode_stack) {
            failure_ = {std::string("the loop closes ") +
                            (singular ? "at a singular configuration" : "in the other assembly mode") + " at sample " +
                            std::to_string(k),
                        residual_.norm(), 0, singular ? 0 : 1};
            mode_sign_ = mode_before;
            return 1;
          }
        }
      }
      fill_state(qc, CMapVec(v_ind.data() + k * n_ind_, n_ind_), q.data() + k * nq_, v.data() + k * nv_,
                 S.data() + k * nv_ * n_ind_, drift.data() + k * nv_, jac.data() + k * n_task_ * n_ind_, nullptr,
                 pos.data() + 3 * k, rot.data() + 9 * k);
    }
    if (use_guess) {  // the last sample becomes the warm start (and fixes the mode if unset)
      VectorXd last = qc;
      CMapVec qi(q_ind.data() + (n - 1) * n_ind_, n_ind_);
      if (!close_from(qi, last, qc, true)) return 1;
    }
    return 0;
  }

  // ---------------------------------------------------------------- dynamics from a state
  void mass_and_bias(CArr q, CArr v, CArr S, CArr drift, Arr M_ind, Arr h_ind) {
    check_state(q, v, S, drift, 1);
    need(M_ind.size(), size_t(n_ind_ * n_ind_), "M_ind");
    need(h_ind.size(), n_ind_, "h_ind");
    CMapVec qv(q.data(), nq_), vv(v.data(), nv_), dv(drift.data(), nv_);
    CMapRow Sm(S.data(), nv_, n_ind_);
    const MatrixXd &M = mass(qv);
    MapRow(M_ind.data(), n_ind_, n_ind_).noalias() = Sm.transpose() * M * Sm;
    MapVec(h_ind.data(), n_ind_).noalias() = Sm.transpose() * rnea_at(qv, vv, dv);
  }

  void gravity_terms(CArr q, CArr S, Arr g_ind) {
    need(q.size(), nq_, "q");
    need(S.size(), size_t(nv_ * n_ind_), "S");
    need(g_ind.size(), n_ind_, "g_ind");
    CMapVec qv(q.data(), nq_);
    MapVec(g_ind.data(), n_ind_).noalias() =
        CMapRow(S.data(), nv_, n_ind_).transpose() * gravity_at(qv);
  }

  // tau_ind = S^T rnea(q, v, S a_ind + drift) for N states (N = 1 for one state).
  void inverse_dynamics(CArr q, CArr v, CArr S, CArr drift, CArr a_ind, Arr tau, size_t n) {
    check_state(q, v, S, drift, n);
    need(a_ind.size(), n * n_ind_, "a_ind");
    need(tau.size(), n * n_ind_, "tau");
    VectorXd a(nv_);
    for (size_t k = 0; k < n; ++k) {
      CMapRow Sm(S.data() + k * nv_ * n_ind_, nv_, n_ind_);
      a.noalias() = Sm * CMapVec(a_ind.data() + k * n_ind_, n_ind_);
      a += CMapVec(drift.data() + k * nv_, nv_);
      MapVec(tau.data() + k * n_ind_, n_ind_).noalias() =
          Sm.transpose() * rnea_at(CMapVec(q.data() + k * nq_, nq_), CMapVec(v.data() + k * nv_, nv_), a);
    }
  }

  // M_m, V_m, G_m of Eq. 3-5 (status 2: singular task Jacobian).
  int task_terms(CArr q, CArr v, CArr S, CArr drift, CArr jac, CArr jdv, Arr M_m, Arr V_m, Arr G_m) {
    check_state(q, v, S, drift, 1);
    need(jac.size(), size_t(n_task_ * n_ind_), "jacobian");
    need(jdv.size(), n_task_, "jacobian_dot_v");
    need(M_m.size(), n_task_ * n_task_, "M_m");
    need(V_m.size(), n_task_, "V_m");
    need(G_m.size(), n_task_, "G_m");
    if (n_ind_ != n_task_) throw std::invalid_argument("task terms need as many independent joints as task rows");
    return task_terms_raw(CMapVec(q.data(), nq_), CMapVec(v.data(), nv_), CMapRow(S.data(), nv_, n_ind_),
                          CMapVec(drift.data(), nv_), CMapRow(jac.data(), n_task_, n_ind_),
                          CMapVec(jdv.data(), n_task_), M_m.data(), V_m.data(), G_m.data());
  }

  // ---------------------------------------------------------------- one call from q_ind
  // The calls of Mechanism.inverse_dynamics / forward_dynamics / task_dynamics: q_ind, v_ind and
  // a_ind (or tau_ind) read in place (vector_in), the results new numpy arrays. They return the
  // result, or a status (an int): 1 the closure failed, 3 singular M_ind, 2 singular J, 4 an input
  // that is not a finite float64 vector of n_ind (the wrapper checks and converts, and calls
  // again), 5 task terms on a mechanism with n_ind != n_task.

  // tau_ind = S^T rnea(q, v, S a_ind + drift) with the loop closure, shape (n_ind,).
  nb::object inverse_dynamics_ind(nb::handle q_in, nb::handle v_in, nb::handle a_in) {
    const double *q_ind = vector_in(q_in, n_ind_), *v_ind = vector_in(v_in, n_ind_), *a_ind = vector_in(a_in, n_ind_);
    if (!q_ind || !v_ind || !a_ind) return nb::int_(BAD_INPUT);
    if (!joint_state_into(CMapVec(q_ind, n_ind_), CMapVec(v_ind, n_ind_))) return nb::int_(1);
    a_.noalias() = s_ * CMapVec(a_ind, n_ind_);
    a_ += drift_;
    nb::object tau = array_out(n_ind_);
    MapVec(data_of(tau), n_ind_).noalias() = s_.transpose() * rnea_at(qs_, vs_, a_);
    return tau;
  }

  // reduced forward dynamics a_ind = M_ind^-1 (tau_ind - h_ind), shape (n_ind,).
  nb::object forward_dynamics_ind(nb::handle q_in, nb::handle v_in, nb::handle tau_in) {
    const double *q_ind = vector_in(q_in, n_ind_), *v_ind = vector_in(v_in, n_ind_);
    const double *tau_ind = vector_in(tau_in, n_ind_);
    if (!q_ind || !v_ind || !tau_ind) return nb::int_(BAD_INPUT);
    if (!joint_state_into(CMapVec(q_ind, n_ind_), CMapVec(v_ind, n_ind_))) return nb::int_(1);
    h_ind_.noalias() = s_.transpose() * rnea_at(qs_, vs_, drift_);
    sm_.noalias() = s_.transpose() * mass(qs_);
    m_ind_.noalias() = sm_ * s_;
    mass_lu_.compute(m_ind_);
    if (!(std::abs(mass_lu_.determinant()) > 0.0)) return nb::int_(3);
    nb::object a = array_out(n_ind_);
    MapVec(data_of(a), n_ind_) = mass_lu_.solve(CMapVec(tau_ind, n_ind_) - h_ind_);
    return a;
  }

  // (M_m (n_task, n_task), V_m (n_task,), G_m (n_task,), J (n_task, n_ind)) with the closure.
  nb::object task_dynamics_ind(nb::handle q_in, nb::handle v_in) {
    if (n_ind_ != n_task_) return nb::int_(5);
    const double *q_ind = vector_in(q_in, n_ind_), *v_ind = vector_in(v_in, n_ind_);
    if (!q_ind || !v_ind) return nb::int_(BAD_INPUT);
    if (!close_warm(CMapVec(q_ind, n_ind_), qc_)) return nb::int_(1);
    qs_.resize(nq_);
    vs_.resize(nv_);
    drift_.resize(nv_);
    s_.resize(nv_, n_ind_);
    nb::object M_m = array_out(n_task_, n_task_), V_m = array_out(n_task_), G_m = array_out(n_task_),
               jac = array_out(n_task_, n_ind_);
    Eigen::Vector3d pos;
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rot;
    fill_state(qc_, CMapVec(v_ind, n_ind_), qs_.data(), vs_.data(), s_.data(), drift_.data(), data_of(jac),
               jdv_.data(), pos.data(), rot.data());
    const int status = task_terms_raw(qs_, vs_, s_, drift_, CMapRow(data_of(jac), n_task_, n_ind_), jdv_,
                                      data_of(M_m), data_of(V_m), data_of(G_m));
    if (status) return nb::int_(status);
    PyObject *out = PyTuple_New(4);
    if (!out) throw nb::python_error();
    PyTuple_SET_ITEM(out, 0, M_m.release().ptr());
    PyTuple_SET_ITEM(out, 1, V_m.release().ptr());
    PyTuple_SET_ITEM(out, 2, G_m.release().ptr());
    PyTuple_SET_ITEM(out, 3, jac.release().ptr());
    return nb::steal(out);
  }

  // ---------------------------------------------------------------- haptic::ChainApi (src/loop.cpp)
  int api_nv() const override { return nv_; }
  int api_n_ind() const override { return n_ind_; }
  int api_n_task() const override { return n_task_; }
  bool api_state(const double *q_ind, const double *v_ind, bool jacobian_dot_v, haptic::ChainState &st) override {
    if (!close_warm(CMapVec(q_ind, n_ind_), qc_)) return false;
    st.q.resize(nq_);
    st.v.resize(nv_);
    st.drift.resize(nv_);
    st.jdv.resize(n_task_);
    st.S.resize(nv_, n_ind_);
    st.jac.resize(n_task_, n_ind_);
    fill_state(qc_, CMapVec(v_ind, n_ind_), st.q.data(), st.v.data(), st.S.data(), st.drift.data(), st.jac.data(),
               jacobian_dot_v ? st.jdv.data() : nullptr, st.position.data(), st.rotation.data());
    return true;
  }
  void api_mass(const haptic::ChainState &st, MatrixXd &M_ind) override {
    const MatrixXd &M = mass(st.q);
    sm_.noalias() = st.S.transpose() * M;
    M_ind.noalias() = sm_ * st.S;
  }
  void api_bias(const haptic::ChainState &st, VectorXd &h_ind) override {
    h_ind.noalias() = st.S.transpose() * rnea_at(st.q, st.v, st.drift);
  }
  void api_independent(const haptic::ChainState &st, VectorXd &q_ind) const override { independent_of(st.q, q_ind); }
  void api_inverse_dynamics(const haptic::ChainState &st, const VectorXd &a_ind, VectorXd &tau) override {
    a_.noalias() = st.S * a_ind;
    a_ += st.drift;
    tau.noalias() = st.S.transpose() * rnea_at(st.q, st.v, a_);
  }

 private:

  void check_state(const CArr &q, const CArr &v, const CArr &S, const CArr &drift, size_t n) const {
    need(q.size(), n * nq_, "q");
    need(v.size(), n * nv_, "v");
    need(S.size(), n * nv_ * n_ind_, "S");
    need(drift.size(), n * nv_, "drift");
  }

  // ---------------------------------------------------------------- kinematics reused
  // For joints with a constant motion subspace S_i and no bias c_i (revolute and prismatic, any
  // axis), the velocities and accelerations of forwardKinematics(q, v, 0) and the passes of rnea
  // are computed here on the placements liMi that the last closure left in data_ (Pinocchio's
  // own calls recompute every joint transform, three times per state). The same operations in
  // the same order as Pinocchio's kinematics.hxx and rnea.hxx, so the same numbers.
  static bool same(const Eigen::Ref<const VectorXd> &a, const VectorXd &b) {
    return a.size() == b.size() && std::equal(a.data(), a.data() + a.size(), b.data());
  }

  void setup_passes() {
    // (continuous joints too: the same motion subspace as a revolute joint's, on (cos, sin))
    static const std::vector<std::string> constant = {
        "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
        "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
        "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"};
    const size_t nj = size_t(model_.njoints);
    axis_.assign(nj, pin::Motion::Zero());
    subspace_.assign(nj, -1);
    crba_fast_ = true;
    vidx_.assign(nj, 0);
    vxs_.assign(nj, pin::Motion::Zero());
    agf_.assign(nj, pin::Motion::Zero());
    f_.assign(nj, pin::Force::Zero());
    fast_ = true;
    pin::forwardKinematics(model_, data_, q_warm_);
    for (size_t i = 1; i < nj; ++i) {
      const std::string name = model_.joints[i].shortname();
      if (std::find(constant.begin(), constant.end(), name) == constant.end() || model_.joints[i].nv() != 1) {
        fast_ = false;
        return;
      }
      vidx_[i] = model_.joints[i].idx_v();
      axis_[i] = pin::Motion(Eigen::Matrix<double, 6, 1>(data_.joints[i].S().matrix().col(0)));
      // crba_pass: Pinocchio's own Inertia x S product of the aligned types (its rounding), or its crba
      const auto at = std::find(constant.begin(), constant.end(), name) - constant.begin();
      static const int codes[] = {0, 1, 2, -1, 3, 4, 5, -1, 0, 1, 2, -1};
      subspace_[i] = codes[at];
      if (subspace_[i] < 0) crba_fast_ = false;
    }
    tau_pass_ = VectorXd::Zero(nv_);
  }

  // forwardKinematics(q, v, 0) on the placements in data_: data_.v, data_.a (and v_i x S_i v_i).
  void motion_pass(const Eigen::Ref<const VectorXd> &v) {
    data_.v[0].setZero();
    data_.a[0].setZero();
    for (pin::JointIndex i = 1; i < pin::JointIndex(model_.njoints); ++i) {
      const pin::JointIndex parent = model_.parents[i];
      const pin::Motion vj = axis_[i] * v[vidx_[i]];
      data_.v[i] = vj;
      if (parent > 0) data_.v[i] += data_.liMi[i].actInv(data_.v[parent]);
      vxs_[i] = data_.v[i] ^ vj;
      data_.a[i] = vxs_[i];
      data_.a[i] += data_.liMi[i].actInv(data_.a[parent]);
    }
  }

  // rnea(q, v, a) on the placements and velocities of motion_pass (with_velocity false: v = 0).
  const VectorXd &rnea_pass(const Eigen::Ref<const VectorXd> &a, bool with_velocity) {
    agf_[0] = -model_.gravity;
    for (pin::JointIndex i = 1; i < pin::JointIndex(model_.njoints); ++i) {
      const pin::JointIndex parent = model_.parents[i];
      if (with_velocity) {
        agf_[i] = vxs_[i];
        agf_[i] += axis_[i] * a[vidx_[i]];
      } else {
        agf_[i] = axis_[i] * a[vidx_[i]];
      }
      agf_[i] += data_.liMi[i].actInv(agf_[parent]);
      f_[i] = model_.inertias[i] * agf_[i];
      if (with_velocity) f_[i] += data_.v[i].cross(model_.inertias[i] * data_.v[i]);
    }
    for (pin::JointIndex i = pin::JointIndex(model_.njoints) - 1; i > 0; --i) {
      tau_pass_[vidx_[i]] = axis_[i].dot(f_[i]);
      const pin::JointIndex parent = model_.parents[i];
      if (parent > 0) f_[parent] += data_.liMi[i].act(f_[i]);
    }
    tau_pass_.array() += model_.armature.array() * a.array();
    return tau_pass_;
  }

  // rnea(q, v, a) and g(q): by the passes when data_ holds the kinematics of (q, v), else Pinocchio's.
  const VectorXd &rnea_at(const Eigen::Ref<const VectorXd> &q, const Eigen::Ref<const VectorXd> &v,
                          const Eigen::Ref<const VectorXd> &a) {
    if (kin_valid_ && same(q, kin_q_) && same(v, kin_v_)) return rnea_pass(a, true);
    kin_valid_ = false;
    return pin::rnea(model_, data_, q, v, a);
  }
  const VectorXd &gravity_at(const Eigen::Ref<const VectorXd> &q) {
    if (kin_valid_ && same(q, kin_q_)) return rnea_pass(zeros_, false);
    kin_valid_ = false;
    return pin::computeGeneralizedGravity(model_, data_, q);
  }

  // crba(q) (Pinocchio's local convention) on the placements in data_: crbaLocalConvention's
  // backward pass (Ycrb, Fcrb, the upper triangle of M) and the armature, without its forward
  // pass's joint transforms.
  void crba_pass() {
    for (pin::JointIndex i = 1; i < pin::JointIndex(model_.njoints); ++i) data_.Ycrb[i] = model_.inertias[i];
    for (pin::JointIndex i = pin::JointIndex(model_.njoints) - 1; i > 0; --i) {
      const int iv = vidx_[i], subtree = data_.nvSubtree[i];
      data_.Fcrb[i].col(iv) = inertia_times_subspace(data_.Ycrb[i], subspace_[i]);
      data_.M.block(iv, iv, 1, subtree).noalias() =
          axis_[i].toVector().transpose() * data_.Fcrb[i].middleCols(iv, subtree);
      const pin::JointIndex parent = model_.parents[i];
      if (parent > 0) {
        data_.Ycrb[parent] += data_.liMi[i].act(data_.Ycrb[i]);
        auto parent_f = data_.Fcrb[parent].middleCols(iv, subtree);
        pin::forceSet::se3Action(data_.liMi[i], data_.Fcrb[i].middleCols(iv, subtree), parent_f);
      }
    }
    data_.M.diagonal() += model_.armature;
  }

  // Y S for the joint's motion subspace (0..2: revolute about x, y, z; 3..5: prismatic along x,
  // y, z) by Pinocchio's specialised products (crbaLocalConvention's Ycrb * jdata.S()).
  static Eigen::Matrix<double, 6, 1> inertia_times_subspace(const pin::Inertia &y, int code) {
    switch (code) {
      case 0: return y * pin::JointMotionSubspaceRevoluteTpl<double, 0, 0>();
      case 1: return y * pin::JointMotionSubspaceRevoluteTpl<double, 0, 1>();
      case 2: return y * pin::JointMotionSubspaceRevoluteTpl<double, 0, 2>();
      case 3: return y * pin::JointMotionSubspacePrismaticTpl<double, 0, 0>();
      case 4: return y * pin::JointMotionSubspacePrismaticTpl<double, 0, 1>();
      default: return y * pin::JointMotionSubspacePrismaticTpl<double, 0, 2>();
    }
  }

  // g(q) into g_pass_ from crba_pass's composite inertias: in a uniform field the subtree of
  // joint i carries the force Ycrb_i a_g,i (a_g,i = -gravity in frame i, oMi^-1 (-g)), so
  // g_i = S_i^T Ycrb_i a_g,i (what rnea(q, 0, 0)'s backward pass sums joint by joint).
  void gravity_from_composites() {
    const pin::Motion minus_g = -model_.gravity;
    for (pin::JointIndex i = 1; i < pin::JointIndex(model_.njoints); ++i)
      g_pass_[vidx_[i]] = axis_[i].dot(data_.Ycrb[i] * data_.oMi[i].actInv(minus_g));
  }

  // M(q) (symmetric); with_gravity: also g(q) into g_pass_ when the passes ran (gravity_valid_).
  const MatrixXd &mass(const Eigen::Ref<const VectorXd> &q, bool with_gravity = false) {
    gravity_valid_ = false;
    if (kin_valid_ && crba_fast_ && same(q, kin_q_)) {
      crba_pass();
      if (with_gravity) {
        gravity_from_composites();
        gravity_valid_ = true;
      }
    } else {
      if (kin_valid_ && !same(q, kin_q_)) kin_valid_ = false;  // (crba sets the placements of q, not v or a)
      pin::crba(model_, data_, q);
    }
    data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose().triangularView<Eigen::StrictlyLower>();
    return data_.M;
  }

  template <typename Q, typename V, typename SM, typename D, typename JM, typename JD>
  int task_terms_raw(const Q &q, const V &v, const SM &S, const D &drift, const JM &jac, const JD &jdv, double *M_m,
                     double *V_m, double *G_m) {
    // dynamics.task_space_terms with Y = J^-T S^T: M_m = Y M Y^T, G_m = Y g, V_m = Y rnea(q, v,
    // drift) - G_m - M_m Jdot v, in the independent space: M_m = J^-T M_ind J^-1 with
    // M_ind = S^T M S (symmetric), G_m = J^-T S^T g, ... (n_task x n_task solves, no (n_task, nv) Y)
    jt_ = jac.transpose();
    task_lu_.compute(jt_);
    if (!(std::abs(task_lu_.determinant()) > 0.0)) return 2;
    MapRow Mm(M_m, n_task_, n_task_);
    MapVec Vm(V_m, n_task_), Gm(G_m, n_task_);
    const MatrixXd &M = mass(q, true);
    ms_.noalias() = M * S;
    m_ind_.noalias() = S.transpose() * ms_;
    g_ind_.noalias() = S.transpose() * (gravity_valid_ ? g_pass_ : gravity_at(q));
    h_ind_.noalias() = S.transpose() * rnea_at(q, v, drift);
    jt_inv_ = task_lu_.inverse();  // J^-T (n_task small: one inverse, then lazy products)
    half_.noalias() = jt_inv_ * m_ind_;
    Mm.noalias() = half_ * jt_inv_.transpose();
    Gm.noalias() = jt_inv_ * g_ind_;
    Vm.noalias() = jt_inv_ * h_ind_;
    Vm -= Gm;
    Vm.noalias() -= Mm * jdv;
    return 0;
  }

  static Eigen::Matrix3d rotation_zyx(double rx, double ry, double rz) {  // kinematics.rotation_zyx
    const double cx = std::cos(rx), sx = std::sin(rx), cy = std::cos(ry), sy = std::sin(ry);
    const double cz = std::cos(rz), sz = std::sin(rz);
    Eigen::Matrix3d r;
    r << cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx, sz * cy, sz * sy * sx + cz * cx,
        sz * sy * cx - cz * sx, -sy, cy * sx, cy * cx;
    return r;
  }

  // Newton on [loop residual; P_lin p + P_ang log3(R_target^T R) - target] over the whole q from
  // start (Mechanism._solve_pose); false (failure_ set) when it does not converge.
  bool pose_newton(const VectorXd &xy, const Eigen::Matrix3d &r_target, const Eigen::Ref<const VectorXd> &start,
                   double tolerance, int max_iterations, VectorXd &q) {
    const Eigen::Index n = n_c_ + n_task_;
    q = start;
    pose_residual_.resize(n);
    pose_jacobian_.resize(n, nv_);
    Eigen::Matrix3d jlog;
    double norm = INFINITY;
    int iteration = 0;
    for (; iteration <= max_iterations; ++iteration) {
      update_constraints(q);
      const pin::SE3 &placement = pin::updateFramePlacement(model_, data_, tool_);
      const Eigen::Matrix3d rot_rel = r_target.transpose() * placement.rotation();
      pose_residual_.head(n_c_) = residual_;
      pose_residual_.tail(n_task_).noalias() = task_p_.leftCols<3>() * placement.translation();
      pose_residual_.tail(n_task_).noalias() += task_p_.rightCols<3>() * pin::log3(rot_rel);
      pose_residual_.tail(n_task_) -= xy;
      norm = pose_residual_.norm();
      if (norm < tolerance) return true;
      if (iteration == max_iterations || !std::isfinite(norm)) break;
      jac_local_.setZero();
      pin::getFrameJacobian(model_, data_, tool_, pin::LOCAL, jac_local_);
      pin::Jlog3(rot_rel, jlog);
      pose_jacobian_.topRows(n_c_) = jac_c_;
      jac_six_.topRows<3>().noalias() = placement.rotation() * jac_local_.topRows<3>();
      jac_six_.bottomRows<3>().noalias() = jlog * jac_local_.bottomRows<3>();
      pose_jacobian_.bottomRows(n_task_).noalias() = task_p_ * jac_six_;
      bool solved = false;
      if (n == nv_) {
        pose_lu_.compute(pose_jacobian_);
        if (pose_lu_.determinant() != 0.0) {
          pose_step_ = pose_lu_.solve(pose_residual_);
          solved = true;
        }
      }
      if (!solved) pose_step_ = pose_jacobian_.completeOrthogonalDecomposition().solve(pose_residual_);
      if (vector_) {
        q -= pose_step_;  // pin.integrate(q, -step) on a vector space
      } else {
        q_moved_.resize(nq_);
        pin::integrate(model_, q, -pose_step_, q_moved_);
        q = q_moved_;
      }
    }
    failure_ = {"out of reach", norm, iteration, 0};
    return false;
  }

  // A point loop's residual and Jacobian rows into full_r_, full_j_ after computeJointJacobians:
  // PointAnchorConstraintModel's calc (its position error) and jacobian, the same expressions in
  // the same order (point-constraint-model-base.hxx), without what calc adds for the contact
  // solvers (the velocity and acceleration errors, the A matrices) on every Newton iteration.
  void point_loop(Loop &loop) {
    const pin::SE3 o_m_c1 = loop.j1 > 0 ? pin::SE3(data_.oMi[loop.j1] * loop.m1) : loop.m1;
    const pin::SE3 o_m_c2 = loop.j2 > 0 ? pin::SE3(data_.oMi[loop.j2] * loop.m2) : loop.m2;
    const pin::SE3 c1_m_c2 = o_m_c1.actInv(o_m_c2);
    const Eigen::Vector3d error = c1_m_c2.translation();  // (no desired offset)
    full_r_.segment<3>(loop.offset) = error;
    auto jac = full_j_.middleRows(loop.offset, 3);
    jac.setZero();
    const auto &sparsity1 = model_.sparsity_pattern_vector[loop.j1], &sparsity2 = model_.sparsity_pattern_vector[loop.j2];
    for (Eigen::Index jj = 0; jj < nv_; ++jj) {
      if (!(sparsity1[jj] || sparsity2[jj])) continue;
      const pin::Data::Matrix6x::ConstColXpr jcol = std::as_const(data_.J).col(jj);
      const pin::MotionRef<const pin::Data::Matrix6x::ConstColXpr> column(jcol);
      if (sparsity1[jj]) {
        const pin::Motion local(o_m_c1.actInv(column));
        jac.col(jj).noalias() -= local.linear();
        jac.col(jj).noalias() += -local.angular().cross(error);
      }
      if (sparsity2[jj]) {
        const pin::Motion local(o_m_c2.actInv(column));
        jac.col(jj) += c1_m_c2.rotation() * local.linear();
      }
    }
  }

  // A point loop's Jdot v into full_d_ after forwardKinematics(q, v, 0): the constraint's
  // acceleration error as PointAnchorConstraintModel's calc computes it.
  void point_drift(Loop &loop) {
    const pin::SE3 o_m_c1 = loop.j1 > 0 ? pin::SE3(data_.oMi[loop.j1] * loop.m1) : loop.m1;
    const pin::SE3 o_m_c2 = loop.j2 > 0 ? pin::SE3(data_.oMi[loop.j2] * loop.m2) : loop.m2;
    const pin::SE3 c1_m_c2 = o_m_c1.actInv(o_m_c2);
    const Eigen::Matrix3d &r12 = c1_m_c2.rotation();
    const Eigen::Vector3d position_error = c1_m_c2.translation();
    const pin::Motion vf1 = loop.m1.actInv(data_.v[loop.j1]), vf2 = loop.m2.actInv(data_.v[loop.j2]);
    const Eigen::Vector3d velocity_component1 = r12 * vf2.linear() - vf1.linear();
    const pin::Motion af1 = loop.m1.actInv(data_.a[loop.j1]), af2 = loop.m2.actInv(data_.a[loop.j2]);
    auto acceleration_error = full_d_.segment<3>(loop.offset);
    acceleration_error.noalias() =
        r12 * (af2.linear() + vf2.angular().cross(vf2.linear())) - (af1.linear() + vf1.angular().cross(vf1.linear()));
    acceleration_error.noalias() -= af1.angular().cross(position_error);
    acceleration_error.noalias() += vf1.angular().cross(vf1.angular().cross(position_error));
    acceleration_error.noalias() -= 2.0 * vf1.angular().cross(velocity_component1);
  }

  // Residual (n_c) and J_c (n_c, nv) at q; leaves oMi and the joint Jacobians in data_.
  void update_constraints(const VectorXd &q) {
    kin_valid_ = false;
    pin::computeJointJacobians(model_, data_, q);
    for (auto &loop : loops_) {
      if (loop.kind == 0) {
        point_loop(loop);
        continue;
      }
      if (loop.kind == 2) {
        hinge_loop(loop);
        continue;
      }
      // frame loop (FrameLoop.residual_jacobian): r = log6(aMb), J = Jlog6(aMb) (J_b - bXa J_a)
      const pin::SE3 a_m_b = (data_.oMi[loop.j1] * loop.m1).actInv(data_.oMi[loop.j2] * loop.m2);
      full_r_.segment<6>(loop.offset) = pin::log6(a_m_b).toVector();
      jac_b6_.setZero();
      if (loop.j2) {
        jac_joint_.setZero();
        pin::getJointJacobian(model_, data_, loop.j2, pin::LOCAL, jac_joint_);
        jac_b6_.noalias() = loop.x2_inv * jac_joint_;
      }
      if (loop.j1) {
        jac_joint_.setZero();
        pin::getJointJacobian(model_, data_, loop.j1, pin::LOCAL, jac_joint_);
        jac_a6_.noalias() = loop.x1_inv * jac_joint_;
        jac_b6_.noalias() -= a_m_b.inverse().toActionMatrix() * jac_a6_;
      }
      pin::Jlog6(a_m_b, jlog6_);
      full_j_.middleRows(loop.offset, 6).noalias() = jlog6_ * jac_b6_;
    }
    select_rows(full_r_, residual_);
    if (!selection_.empty() || !n_c_) {
      for (Eigen::Index i = 0; i < n_c_; ++i) jac_c_.row(i) = full_j_.row(selection_[i]);
    } else {
      jac_c_.noalias() = rows_t_ * full_j_;
    }
  }

  // The rows kept of a stacked vector (rows^T full, by indexing for a selection).
  void select_rows(const VectorXd &full, VectorXd &out) const {
    if (!selection_.empty() || !n_c_) {
      for (Eigen::Index i = 0; i < n_c_; ++i) out[i] = full[selection_[i]];
    } else {
      out.noalias() = rows_t_ * full;
    }
  }

  // J_rel = J_b - bXa J_a (6, nv) into jac_b6_ after computeJointJacobians (HingeLoop._relative_jacobian).
  void relative_jacobian(const Loop &loop, const pin::SE3 &a_m_b) {
    jac_b6_.setZero();
    if (loop.j2) {
      jac_joint_.setZero();
      pin::getJointJacobian(model_, data_, loop.j2, pin::LOCAL, jac_joint_);
      jac_b6_.noalias() = loop.x2_inv * jac_joint_;
    }
    if (loop.j1) {
      jac_joint_.setZero();
      pin::getJointJacobian(model_, data_, loop.j1, pin::LOCAL, jac_joint_);
      jac_a6_.noalias() = loop.x1_inv * jac_joint_;
      jac_b6_.noalias() -= a_m_b.inverse().toActionMatrix() * jac_a6_;
    }
  }

  // A hinge loop's residual and Jacobian rows (HingeLoop.residual_jacobian): [aRb J_rel,lin;
  // -N aRb [u]x J_rel,ang], r = [p_ab; N aRb u].
  void hinge_loop(Loop &loop) {
    const pin::SE3 a_m_b = (data_.oMi[loop.j1] * loop.m1).actInv(data_.oMi[loop.j2] * loop.m2);
    const Eigen::Matrix3d &rot = a_m_b.rotation();
    const Eigen::Vector3d u = loop.basis.row(2).transpose();
    full_r_.segment<3>(loop.offset) = a_m_b.translation();
    full_r_.segment<2>(loop.offset + 3).noalias() = loop.basis.topRows<2>() * (rot * u);
    relative_jacobian(loop, a_m_b);
    full_j_.middleRows(loop.offset, 3).noalias() = rot * jac_b6_.topRows<3>();
    Eigen::Matrix3d skew_u;
    skew_u << 0.0, -u[2], u[1], u[2], 0.0, -u[0], -u[1], u[0], 0.0;
    const Eigen::Matrix<double, 2, 3> rows = -(loop.basis.topRows<2>() * rot * skew_u);
    full_j_.middleRows(loop.offset + 3, 2).noalias() = rows * jac_b6_.bottomRows<3>();
  }

  // A hinge loop's Jdot v after forwardKinematics(q, v, 0) (HingeLoop.drift).
  void hinge_drift(Loop &loop) {
    const pin::SE3 a_m_b = (data_.oMi[loop.j1] * loop.m1).actInv(data_.oMi[loop.j2] * loop.m2);
    const pin::Motion vel_a_in_b = a_m_b.actInv(loop.m1.actInv(data_.v[loop.j1]));
    const pin::Motion xi = loop.m2.actInv(data_.v[loop.j2]) - vel_a_in_b;
    const pin::Motion acc_a = loop.m1.actInv(data_.a[loop.j1]);
    const pin::Motion xi_dot = loop.m2.actInv(data_.a[loop.j2]) - a_m_b.actInv(acc_a) + xi.cross(vel_a_in_b);
    const Eigen::Matrix3d &rot = a_m_b.rotation();
    const Eigen::Vector3d u = loop.basis.row(2).transpose(), w = xi.angular();
    full_d_.segment<3>(loop.offset).noalias() = rot * (w.cross(xi.linear()) + xi_dot.linear());
    full_d_.segment<2>(loop.offset + 3).noalias() =
        loop.basis.topRows<2>() * (rot * (w.cross(w.cross(u)) + xi_dot.angular().cross(u)));
  }

  // Jdot v of every loop into full_d_ after forwardKinematics(q, v, 0) (PointLoop/FrameLoop.drift).
  void loop_drifts() {
    for (auto &loop : loops_) {
      if (loop.kind == 0) {
        point_drift(loop);
        continue;
      }
      if (loop.kind == 2) {
        hinge_drift(loop);
        continue;
      }
      const pin::SE3 a_m_b = (data_.oMi[loop.j1] * loop.m1).actInv(data_.oMi[loop.j2] * loop.m2);
      const pin::Motion acc_a = loop.m1.actInv(data_.a[loop.j1]), acc_b = loop.m2.actInv(data_.a[loop.j2]);
      pin::Jlog6(a_m_b, jlog6_);
      full_d_.segment<6>(loop.offset).noalias() = jlog6_ * (acc_b.toVector() - a_m_b.actInv(acc_a).toVector());
    }
  }

  // -(J_c,pas)^-1 into neg_inv_candidate_ and, in det, its signed pivot ratio sign(det) min|U_ii| /
  // max|U_ii| (kinematics._pivot_ratio: the assembly mode and the distance from a singularity,
  // whatever the units and the size); false when exactly singular.
  bool neg_inv_det(double &det) {
    for (int j = 0; j < n_pas_; ++j) block_.col(j) = jac_c_.col(idx_pas_[j]);
    lu_.compute(block_);
    const auto diagonal = lu_.matrixLU().diagonal();
    const double smallest = diagonal.cwiseAbs().minCoeff(), largest = diagonal.cwiseAbs().maxCoeff();
    if (!(smallest > 0.0) || !std::isfinite(largest)) return false;
    // the row permutation's sign, (-1)^(its inversions) (PermutationMatrix::determinant allocates)
    double sign = 1.0;
    const auto &rows = lu_.permutationP().indices();
    for (Eigen::Index i = 0; i < rows.size(); ++i)
      for (Eigen::Index j = i + 1; j < rows.size(); ++j)
        if (rows[i] > rows[j]) sign = -sign;
    for (Eigen::Index i = 0; i < diagonal.size(); ++i)
      if (diagonal[i] < 0.0) sign = -sign;
    det = sign * (smallest / largest);
    neg_inv_candidate_ = lu_.solve(eye_pas_);  // (Eigen's inverse(): this solve, its identity in a temporary)
    neg_inv_candidate_ *= -1.0;
    return true;
  }

  bool fail(const std::string &reason, double norm, int iterations, int kind = 0) {
    failure_ = {reason, norm, iterations, kind};
    return false;
  }

  // The assembly-mode and singularity check of a converged closure (ClosedChain._accept).
  bool accept(bool invertible, double det, double norm, int iteration) {
    if (!invertible || std::abs(det) < 1e-12) return fail("the loop closes at a singular configuration", norm, iteration);
    if (mode_sign_ == 0.0)
      mode_sign_ = std::copysign(1.0, det);
    else if (std::copysign(1.0, det) != mode_sign_)
      return fail("the loop closed in the other assembly mode", norm, iteration, 1);
    neg_jp_inv_ = neg_inv_candidate_;
    return true;
  }

  // q_ind of q (haptic_pin ClosedChain.independent_coordinates): a continuous joint's angle
  // atan2(sin, cos) unwrapped to the turn nearest the last closure's.
  void independent_of(const VectorXd &q, VectorXd &q_ind) const {
    if (q_ind.size() != n_ind_) q_ind = VectorXd::Zero(n_ind_);
    for (int i = 0; i < n_ind_; ++i) {
      if (!circle_[i]) {
        q_ind[i] = q[idx_ind_q_[i]];
        continue;
      }
      const double angle = std::atan2(q[idx_ind_q_[i] + 1], q[idx_ind_q_[i]]);
      q_ind[i] = angle + 2.0 * M_PI * std::round((q_warm_ind_[i] - angle) / (2.0 * M_PI));
    }
  }

  // q_ind into q (ClosedChain._set_independent).
  void set_independent(VectorXd &q, const Eigen::Ref<const VectorXd> &q_ind) const {
    for (int i = 0; i < n_ind_; ++i) {
      if (circle_[i]) {
        q[idx_ind_q_[i]] = std::cos(q_ind[i]);
        q[idx_ind_q_[i] + 1] = std::sin(q_ind[i]);
      } else {
        q[idx_ind_q_[i]] = q_ind[i];
      }
    }
  }

  // q moved by dq_pas along the passive coordinates (ClosedChain._move_passive): q[pas] += dq_pas
  // on a vector space, else integrate(q, dv) with dv zero on the independent coordinates.
  void move_passive(VectorXd &q, const VectorXd &dq_pas) {
    if (vector_) {
      for (int j = 0; j < n_pas_; ++j) q[idx_pas_[j]] += dq_pas[j];
      return;
    }
    if (pas_vector_) {  // (integrate on vector joints is this addition)
      for (int j = 0; j < n_pas_; ++j) q[idx_pas_q_[j]] += dq_pas[j];
      return;
    }
    dv_.setZero();
    for (int j = 0; j < n_pas_; ++j) dv_[idx_pas_[j]] = dq_pas[j];
    q_moved_.resize(nq_);
    pin::integrate(model_, q, dv_, q_moved_);
    q = q_moved_;
  }

  // (q_ind: the independent coordinates q was closed at, for continuous joints' unwrapped angles)
  void accept_warm(const VectorXd &q, const Eigen::Ref<const VectorXd> *q_ind = nullptr) {
    q_warm_ = q;
    if (q_ind && !vector_)
      q_warm_ind_ = *q_ind;
    else
      independent_of(q, q_warm_ind_);
    if (n_pas_) {
      for (int j = 0; j < n_ind_; ++j) jac_ind_.col(j) = jac_c_.col(idx_ind_[j]);
      s_pas_.noalias() = neg_jp_inv_ * jac_ind_;
    }
  }

  // Newton on the passive coordinates from start (ClosedChain._newton); with check_mode false
  // the converged closure is not checked (the stack checks the mode itself).
  bool newton(const Eigen::Ref<const VectorXd> &q_ind, const Eigen::Ref<const VectorXd> &start, VectorXd &q,
              double &det, int &iterations, bool stack = false) {
    q = start;
    set_independent(q, q_ind);
    if (n_c_ == 0) {
      update_constraints(q);
      return true;
    }
    double norm = INFINITY;
    bool invertible = false;
    det = 0.0;
    int iteration = 0;
    for (; iteration <= max_it_; ++iteration) {
      update_constraints(q);
      norm = residual_.norm();
      if (norm < tol_) {  // -(J_c,pas)^-1 only where it is kept (S_pas, the drift)
        invertible = neg_inv_det(det);
        break;
      }
      if (iteration == max_it_ || !std::isfinite(norm))
        return fail("the loop cannot close: out of reach or singular", norm, iteration);
      // the step -(J_c,pas)^-1 r by the LU factors (no inverse on the way)
      for (int j = 0; j < n_pas_; ++j) block_.col(j) = jac_c_.col(idx_pas_[j]);
      lu_.compute(block_);
      det = lu_.determinant();
      if (det == 0.0 || !std::isfinite(det)) return fail("singular loop-closure Jacobian", norm, iteration);
      step_.noalias() = lu_.solve(residual_);
      step_ *= -1.0;
      const double largest = step_.norm();
      if (!(largest < 0.5)) step_ *= 0.5 / largest;
      move_passive(q, step_);
    }
    iterations = iteration;
    if (stack) {
      if (!invertible) det = 0.0;
      else neg_jp_inv_stack_ = neg_inv_candidate_;
      return true;
    }
    return accept(invertible, det, norm, iteration);
  }

  // close(q_ind, q_guess) of ClosedChain: from the guess, then home, then the seed.
  bool close_from(const Eigen::Ref<const VectorXd> &q_ind, const VectorXd &first, VectorXd &q, bool guessed) {
    Failure first_error;
    bool have_error = false;
    const VectorXd *starts[3] = {&first, has_home_ ? &q_home_ : nullptr, &q_seed_};
    for (int s = 0; s < 3; ++s) {
      if (!starts[s]) continue;
      double det;
      int iterations;
      if (newton(q_ind, *starts[s], q, det, iterations)) {
        accept_warm(q, &q_ind);
        return true;
      }
      if (!have_error) {
        first_error = failure_;
        have_error = true;
      }
      if (s == 0 && guessed && failure_.kind == 1) return false;
    }
    failure_ = first_error;
    return false;
  }

  // close(q_ind) of ClosedChain: warm start moved to first order along the loop.
  bool close_warm(const Eigen::Ref<const VectorXd> &q_ind, VectorXd &q) {
    first_ = q_warm_;
    if (n_pas_) {
      dq_ind_ = q_ind - q_warm_ind_;
      shift_.noalias() = s_pas_ * dq_ind_;
      move_passive(first_, shift_);
    }
    return close_from(q_ind, first_, q, false);
  }

  // S, v and the drift at the closed qc (constraints evaluated there), into the caller's buffers;
  // with jac the tool terms too. Ends with forwardKinematics(q, v, 0) in data_ (or its velocity
  // pass on the placements there, motion_pass).
  void fill_state(const VectorXd &qc, const Eigen::Ref<const VectorXd> &v_ind, double *q, double *v, double *S,
                  double *drift, double *jac, double *jdv, double *pos, double *rot) {
    MapRow Sm(S, nv_, n_ind_);
    Sm.setZero();
    for (int i = 0; i < n_ind_; ++i) Sm(idx_ind_[i], i) = 1.0;
    // the stacked closure keeps -(J_c,pas)^-1 and dq_pas/dq_ind of each sample apart from the warm start
    const MatrixXd *neg_inv = &neg_jp_inv_;
    MatrixXd s_pas_sample;
    const MatrixXd *s_pas = &s_pas_;
    if (stack_sample_) {
      neg_inv = &neg_jp_inv_stack_;
      MatrixXd jac_ind(n_c_, n_ind_);
      for (int j = 0; j < n_ind_; ++j) jac_ind.col(j) = jac_c_.col(idx_ind_[j]);
      s_pas_sample.noalias() = neg_jp_inv_stack_ * jac_ind;
      s_pas = &s_pas_sample;
    }
    for (int j = 0; j < n_pas_; ++j) Sm.row(idx_pas_[j]) = s_pas->row(j);
    MapVec qv(q, nq_), vv(v, nv_), dv(drift, nv_);
    qv = qc;
    vv.noalias() = Sm * v_ind;
    auto &jac_tree = jac_tree_;
    if (jac) {  // joint Jacobians of qc are in data_ (from the last constraint update)
      jac_local_.setZero();
      pin::getFrameJacobian(model_, data_, tool_, pin::LOCAL, jac_local_);
      // LOCAL_WORLD_ALIGNED linear rows = R_tool LOCAL linear rows
      const pin::SE3 &oMtool = pin::updateFramePlacement(model_, data_, tool_);
      jac_six_.topRows<3>().noalias() = oMtool.rotation() * jac_local_.topRows<3>();
      jac_six_.bottomRows<3>() = jac_local_.bottomRows<3>();
      jac_tree.noalias() = task_p_ * jac_six_;
    }
    if (fast_) {  // (the placements of qc are in data_: the velocity pass alone)
      motion_pass(vv);
      kin_valid_ = true, kin_q_ = qc, kin_v_ = vv;
    } else {
      pin::forwardKinematics(model_, data_, qv, vv, zeros_);
    }
    dv.setZero();
    if (n_pas_) {
      loop_drifts();
      select_rows(full_d_, jdot_v_);
      shift_.noalias() = *neg_inv * jdot_v_;
      for (int j = 0; j < n_pas_; ++j) dv[idx_pas_[j]] = shift_[j];
    }
    if (!jac) return;
    MapRow(jac, n_task_, n_ind_).noalias() = jac_tree * Sm;
    if (jdv) {
      MapVec jd(jdv, n_task_);
      const pin::Motion acc_point = pin::getFrameClassicalAcceleration(model_, data_, tool_, pin::LOCAL_WORLD_ALIGNED);
      const pin::Motion acc_local = pin::getFrameAcceleration(model_, data_, tool_, pin::LOCAL);
      Eigen::Matrix<double, 6, 1> six;
      six.head<3>() = acc_point.linear();
      six.tail<3>() = acc_local.angular();
      jd.noalias() = task_p_ * six;
      jd.noalias() += jac_tree * dv;
    }
    const pin::SE3 &placement = pin::updateFramePlacement(model_, data_, tool_);
    Eigen::Map<Eigen::Vector3d> pos_map(pos);
    Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> rot_map(rot);
    pos_map = placement.translation();
    rot_map = placement.rotation();
  }

  // joint_state of ClosedChain into qs_, vs_, s_, drift_ (for the one-call dynamics).
  bool joint_state_into(const Eigen::Ref<const VectorXd> &q_ind, const Eigen::Ref<const VectorXd> &v_ind) {
    VectorXd &qc = qc_;
    if (!close_warm(q_ind, qc)) return false;
    qs_.resize(nq_);
    vs_.resize(nv_);
    drift_.resize(nv_);
    s_.resize(nv_, n_ind_);
    fill_state(qc, v_ind, qs_.data(), vs_.data(), s_.data(), drift_.data(), nullptr, nullptr, nullptr, nullptr);
    return true;
  }

 public:
  // stacked closure: fill_state reads the sample's own -(J_c,pas)^-1
  bool stack_sample_ = false;

 private:
  pin::Model model_;
  pin::Data data_;
  std::vector<Loop> loops_;
  std::vector<int> idx_ind_, idx_pas_;
  int nv_ = 0, nq_ = 0, n_ind_ = 0, n_pas_ = 0;
  bool vector_ = true;               // nq == nv: q moves by addition (else pin::integrate)
  bool pas_vector_ = true;           // every passive joint a vector joint: passive steps by addition
  std::vector<int> idx_pas_q_;       // (then the configuration index of each passive coordinate)
  std::vector<int> idx_ind_q_;       // configuration index of each independent joint
  std::vector<bool> circle_;         // a continuous independent joint: (cos, sin) at idx_ind_q_
  VectorXd dv_, q_moved_;            // move_passive's work
  Eigen::Index n_c_ = 0;
  pin::FrameIndex tool_ = 0;
  int n_task_ = 0;
  MatrixXd task_p_;  // P (n_task, 6)
  double tol_;
  int max_it_;
  VectorXd q_warm_, q_warm_ind_, q_seed_, q_home_, zeros_;
  bool has_home_ = false;
  MatrixXd s_pas_, neg_jp_inv_, neg_inv_candidate_, neg_jp_inv_stack_;
  double mode_sign_ = 0.0;
  VectorXd residual_;
  MatrixXd jac_c_, jac_loop_;
  MatrixXd rows_t_;                    // (n_c, n_rows): the rows kept of the stacked loop rows
  std::vector<Eigen::Index> selection_;  // the same as indices, when they are coordinate rows
  VectorXd full_r_, full_d_;
  MatrixXd full_j_;
  pin::Data::Matrix6x jac_joint_, jac_a6_, jac_b6_;
  Eigen::Matrix<double, 6, 6> jlog6_;
  pin::Data::Matrix6x jac_world_, jac_local_;
  VectorXd qs_, vs_, drift_;
  RowMat s_;
  Failure failure_;
  MatrixXd block_, jac_ind_, eye_pas_;
  Eigen::PartialPivLU<MatrixXd> lu_;
  VectorXd step_, shift_, jdot_v_, dq_ind_, first_, qc_, a_;
  MatrixXd jac_tree_, jac_six_;
  VectorXd pose_residual_, pose_step_;
  MatrixXd st_, y_, ym_, sm_;
  MatrixXd pose_jacobian_;
  Eigen::PartialPivLU<MatrixXd> pose_lu_;
  // the kinematics reused (motion_pass, rnea_pass): valid while data_ holds (kin_q_, kin_v_)
  bool fast_ = false, kin_valid_ = false, crba_fast_ = false;
  std::vector<int> subspace_;  // crba_pass: the aligned joint types (inertia_times_subspace), -1 other
  std::vector<pin::Motion> axis_, vxs_, agf_;
  std::vector<pin::Force> f_;
  std::vector<int> vidx_;
  VectorXd kin_q_, kin_v_, tau_pass_;
  MatrixXd jt_, jt_inv_, ms_, m_ind_, half_;  // task_terms_raw's work
  VectorXd g_ind_, h_ind_, g_pass_;
  bool gravity_valid_ = false;
  Eigen::PartialPivLU<MatrixXd> task_lu_, mass_lu_;
  VectorXd jdv_;
};

}  // namespace

void bind_loop(nb::module_ &m);  // src/loop.cpp

NB_MODULE(_kernel, m) {
  if (_import_array() < 0) throw nb::python_error();  // NumPy's C API (the one-call entries' boundary)
  m.doc() = "Closed-chain kinematics and dynamics of haptic_pin in C++ (see haptic_pin._kernel_chain).";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  nb::class_<haptic::ChainApi>(m, "ChainApi");
  nb::class_<Chain, haptic::ChainApi>(m, "Chain")
      .def(nb::init<const std::string &, const std::vector<std::tuple<std::string, int, CArr, std::string, CArr>> &,
                    const std::vector<std::tuple<std::string, int, int, CArr, int>> &, CArr, CArr, CArr,
                    const std::vector<std::tuple<int, int, CArr, int, CArr, CArr>> &, CArr, const std::vector<int> &,
                    int, CArr, CArr, double, int>())
      .def_prop_ro("nv", &Chain::nv)
      .def_prop_ro("n_ind", &Chain::n_ind)
      .def_prop_ro("n_constraints", &Chain::n_constraints)
      .def_prop_ro("n_task", &Chain::n_task)
      .def_prop_ro("njoints", &Chain::njoints)
      .def("failure",
           [](const Chain &c) {
             const Failure &f = c.failure();
             return std::make_tuple(f.reason, f.residual, f.iterations, f.kind);
           })
      .def("get_warm", [](const Chain &c) {
        auto [q, s, n, mode, has_home, home] = c.get_warm();
        const RowMat sr = s, nr = n;  // row-major copies for numpy
        return std::make_tuple(std::vector<double>(q.data(), q.data() + q.size()),
                               std::vector<double>(sr.data(), sr.data() + sr.size()),
                               std::vector<double>(nr.data(), nr.data() + nr.size()), mode, has_home,
                               std::vector<double>(home.data(), home.data() + home.size()));
      })
      .def("warm_ind",
           [](const Chain &c) {
             const VectorXd &w = c.warm_ind();
             return std::vector<double>(w.data(), w.data() + w.size());
           })
      .def("set_warm", &Chain::set_warm)
      .def("set_home", &Chain::set_home)
      .def("warm_start", &Chain::warm_start)
      .def("close", &Chain::close)
      .def("close_guess", &Chain::close_guess)
      .def("adopt", &Chain::adopt)
      .def("solve_pose", &Chain::solve_pose)
      .def("ik_along", &Chain::ik_along)
      .def("state", &Chain::state)
      .def("states",
           [](Chain &c, CArr q_ind, CArr v_ind, CArr q_guess, bool use_guess, Arr q, Arr v, Arr S, Arr drift, Arr jac,
              Arr pos, Arr rot) {
             c.stack_sample_ = use_guess;
             int status;
             try {
               status = c.states(q_ind, v_ind, q_guess, use_guess, q, v, S, drift, jac, pos, rot);
             } catch (...) {
               c.stack_sample_ = false;
               throw;
             }
             c.stack_sample_ = false;
             return status;
           })
      .def("mass_and_bias", &Chain::mass_and_bias)
      .def("gravity", &Chain::gravity_terms)
      .def("inverse_dynamics", &Chain::inverse_dynamics)
      .def("task_terms", &Chain::task_terms)
      // (nb::handle: read in place by vector_in; .none(): None reaches it too, as bad input)
      .def("inverse_dynamics_ind", &Chain::inverse_dynamics_ind, nb::arg("q_ind").none(), nb::arg("v_ind").none(),
           nb::arg("a_ind").none())
      .def("forward_dynamics_ind", &Chain::forward_dynamics_ind, nb::arg("q_ind").none(), nb::arg("v_ind").none(),
           nb::arg("tau_ind").none())
      .def("task_dynamics_ind", &Chain::task_dynamics_ind, nb::arg("q_ind").none(), nb::arg("v_ind").none());
  bind_loop(m);
}
