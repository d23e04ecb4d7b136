// The discrete-time L1 adaptive controller's control step (l1/controller.py's
// L1AdaptiveController), compiled: the predictor, the piecewise-constant adaptation and
// the filter of one design, its state held here, two calls a tick instead of a dozen
// small numpy products.
#pragma once

#include <Eigen/Core>

namespace l1wbc {

/// One L1 design's step. Matrices row-major as numpy gives them; the same operations in
/// the same order as the Python reference:
///   compute(x, drive):  e = xhat - x;  every steps_per_adaptation calls
///                       sigma = Gamma e, s_in = B_d sigma;  w = [sigma; drive];
///                       u = C_f xf + D_f w
///   commit(applied):    xf = A_f xf + B_f w;  xhat = A_d xhat + B_app applied + s_in
/// (B_app = B_d[:, :m] omega0, folded by the caller; applied defaults to the pending u).
class L1Kernel {
 public:
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

  L1Kernel(RowMatrix ad, RowMatrix bd, RowMatrix bd_applied, RowMatrix af, RowMatrix bf,
           RowMatrix cf, RowMatrix df, RowMatrix gamma, int steps_per_adaptation);

  int n() const { return int(ad_.rows()); }      ///< states (and estimates)
  int m() const { return int(bd_applied_.cols()); }  ///< inputs
  int filter_order() const { return int(af_.rows()); }
  int inputs() const { return int(bf_.cols()); }  ///< [sigma; drive]
  long steps() const { return k_; }

  /// Xhat = x0, sigma = 0, the filter at rest.
  void reset(const double* x0);
  /// Xhat and the filter's state set at an adaptation period's start: the next compute()
  /// adapts (sigma, kept until then, is recomputed from Xhat - x).
  void set_state(const double* x_hat, const double* filter_state);
  /// Writes u (m), then sigma (n), then the prediction error (n) into out.
  void compute(const double* x, const double* drive, double* out);
  /// Advances the predictor and the filter; applied (m) or nullptr (the computed u).
  /// Throws std::logic_error without a compute() before it.
  void commit(const double* applied);

  const Eigen::VectorXd& x_hat() const { return x_hat_; }
  const Eigen::VectorXd& sigma() const { return sigma_; }
  const Eigen::VectorXd& filter_state() const { return filter_; }

 private:
  RowMatrix ad_, bd_, bd_applied_, af_, bf_, cf_, df_, gamma_;
  int steps_per_adaptation_;
  Eigen::VectorXd x_hat_, sigma_, sigma_input_, inputs_, filter_, u_;
  Eigen::VectorXd x_hat_next_, filter_next_;  // (scratch: no allocation per tick)
  long k_ = 0;
  bool pending_ = false;
};

}  // namespace l1wbc
