// See l1_kernel.hpp.
#include "l1_kernel.hpp"

#include <stdexcept>
#include <utility>

namespace l1wbc {

L1Kernel::L1Kernel(RowMatrix ad, RowMatrix bd, RowMatrix bd_applied, RowMatrix af,
                   RowMatrix bf, RowMatrix cf, RowMatrix df, RowMatrix gamma,
                   int steps_per_adaptation)
    : ad_(std::move(ad)), bd_(std::move(bd)), bd_applied_(std::move(bd_applied)),
      af_(std::move(af)), bf_(std::move(bf)), cf_(std::move(cf)), df_(std::move(df)),
      gamma_(std::move(gamma)), steps_per_adaptation_(steps_per_adaptation) {
  const auto n = ad_.rows(), m = bd_applied_.cols(), order = af_.rows();
  if (ad_.cols() != n || bd_.rows() != n || bd_.cols() != n || bd_applied_.rows() != n ||
      af_.cols() != order || bf_.rows() != order || cf_.cols() != order ||
      cf_.rows() != m || df_.rows() != m || df_.cols() != bf_.cols() ||
      bf_.cols() <= n || gamma_.rows() != n || gamma_.cols() != n ||
      steps_per_adaptation_ < 1)
    throw std::invalid_argument("L1Kernel: the design's matrices do not fit together");
  x_hat_ = sigma_ = sigma_input_ = Eigen::VectorXd::Zero(n);
  inputs_ = Eigen::VectorXd::Zero(bf_.cols());
  filter_ = filter_next_ = Eigen::VectorXd::Zero(order);
  x_hat_next_ = Eigen::VectorXd::Zero(n);
  u_ = Eigen::VectorXd::Zero(m);
}

void L1Kernel::reset(const double* x0) {
  x_hat_ = Eigen::Map<const Eigen::VectorXd>(x0, n());
  sigma_.setZero();
  sigma_input_.setZero();
  inputs_.setZero();
  filter_.setZero();
  k_ = 0;
  pending_ = false;
}

void L1Kernel::set_state(const double* x_hat, const double* filter_state) {
  x_hat_ = Eigen::Map<const Eigen::VectorXd>(x_hat, n());
  filter_ = Eigen::Map<const Eigen::VectorXd>(filter_state, filter_order());
  k_ = 0;
  pending_ = false;
}

void L1Kernel::compute(const double* x, const double* drive, double* out) {
  const int n = this->n(), m = this->m();
  Eigen::Map<Eigen::VectorXd> error(out + m + n, n);
  error = x_hat_ - Eigen::Map<const Eigen::VectorXd>(x, n);
  if (k_ % steps_per_adaptation_ == 0) {
    sigma_.noalias() = gamma_ * error;
    sigma_input_.noalias() = bd_ * sigma_;
  }
  inputs_.head(n) = sigma_;
  inputs_.tail(inputs_.size() - n) =
      Eigen::Map<const Eigen::VectorXd>(drive, inputs_.size() - n);
  u_.noalias() = cf_ * filter_;
  u_.noalias() += df_ * inputs_;
  Eigen::Map<Eigen::VectorXd>(out, m) = u_;
  Eigen::Map<Eigen::VectorXd>(out + m, n) = sigma_;
  pending_ = true;
}

void L1Kernel::commit(const double* applied) {
  if (!pending_) throw std::logic_error("commit() called before compute()");
  Eigen::VectorXd& filter = filter_next_;
  filter.noalias() = af_ * filter_;
  filter.noalias() += bf_ * inputs_;
  filter_.swap(filter);
  Eigen::VectorXd& x_hat = x_hat_next_;
  x_hat.noalias() = ad_ * x_hat_;
  if (applied != nullptr)
    x_hat.noalias() += bd_applied_ * Eigen::Map<const Eigen::VectorXd>(applied, m());
  else
    x_hat.noalias() += bd_applied_ * u_;
  x_hat += sigma_input_;
  x_hat_.swap(x_hat);
  ++k_;
  pending_ = false;
}

}  // namespace l1wbc
