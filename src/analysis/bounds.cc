// Interval bound propagation through an actor and branch and bound over a
// box of observations (include/imbue/analysis/certify.h, docs/certify.md).

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <queue>
#include <stdexcept>

#include <fmt/format.h>

#include "imbue/analysis/certify.h"
#include "imbue/core/rng.h"

namespace imbue {
namespace {

// The unit roundoff of fp32.
constexpr double kFloatUnit = 0x1p-24;

// What vcvtneps2bf16 makes of a float: round to nearest even, subnormals
// flushed to (signed) zero.
float RoundToBf16(float x) {
  if (std::fpclassify(x) == FP_SUBNORMAL) return std::signbit(x) ? -0.0f : 0.0f;
  if (!std::isfinite(x)) return x;
  uint32_t bits = std::bit_cast<uint32_t>(x);
  bits += 0x7FFFu + ((bits >> 16) & 1u);
  return std::bit_cast<float>(bits & 0xFFFF0000u);
}

// The largest float <= x, and the smallest >= x.
float FloatDown(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) > x) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
float FloatUp(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

// A bf16 value <= every bf16 rounding of every float >= x (and the mirror):
// the float bound, then its mantissa cut toward -inf (+inf). Rounding to
// nearest is monotone, so [Bf16Down(l), Bf16Up(u)] holds the rounding of
// every float in [l, u]; a subnormal's flush to 0 is covered by taking 0 in.
double Bf16Down(double x) {
  const float f = FloatDown(x);
  uint32_t bits = std::bit_cast<uint32_t>(f);
  const bool negative = std::signbit(f);
  if ((bits & 0xFFFFu) != 0 && negative) bits += 0x10000u;  // More negative.
  bits &= 0xFFFF0000u;
  double down = std::bit_cast<float>(bits);
  if (std::fabs(f) < std::numeric_limits<float>::min()) down = std::min(down, 0.0);
  return down;
}
double Bf16Up(double x) {
  const float f = FloatUp(x);
  uint32_t bits = std::bit_cast<uint32_t>(f);
  const bool negative = std::signbit(f);
  if ((bits & 0xFFFFu) != 0 && !negative) bits += 0x10000u;  // Larger.
  bits &= 0xFFFF0000u;
  double up = std::bit_cast<float>(bits);
  if (std::fabs(f) < std::numeric_limits<float>::min()) up = std::max(up, 0.0);
  return up;
}

// The bound on the fp32 rounding error of a sum of n terms in any order
// (Higham's gamma_n), doubled for the pairwise dot instructions of the bf16
// kernel and the bias added after the sum.
double SumErrorFactor(Eigen::Index n) {
  const double k = 2.0 * static_cast<double>(n + 2) * kFloatUnit;
  return k / (1.0 - k);
}

}  // namespace

std::vector<int> ForbiddenActions(const std::vector<double>& prior) {
  std::vector<int> forbidden;
  for (size_t j = 0; j < prior.size(); ++j) {
    if (prior[j] == 0.0) forbidden.push_back(static_cast<int>(j));
  }
  return forbidden;
}

bool MasksForbiddenActions(const nn::Mlp& actor, const std::vector<int>& forbidden) {
  const std::vector<uint8_t>& mask = actor.output_mask();
  if (mask.empty()) return false;
  return std::all_of(forbidden.begin(), forbidden.end(), [&](int j) { return mask[j] == 0; });
}

ActingActor::ActingActor(const nn::Mlp& actor, const nn::ComputeSettings& compute)
    : actor_(&actor), compute_(compute) {
  x_.resize(actor.shape().input, 1);
}

const Eigen::MatrixXf& ActingActor::Probabilities(const float* observation) {
  const nn::ScopedCompute scope(compute_);
  x_ = Eigen::Map<const Eigen::VectorXf>(observation, actor_->shape().input);
  actor_->InferToAct(x_, y_, scratch_a_, scratch_b_, &packed_);
  return y_;
}

ObservationBox FloatBox(const std::vector<double>& lo, const std::vector<double>& hi) {
  if (lo.size() != hi.size()) throw std::invalid_argument("FloatBox: lo and hi differ in size");
  ObservationBox box;
  for (size_t d = 0; d < lo.size(); ++d) {
    if (!(lo[d] <= hi[d]) || !std::isfinite(lo[d]) || !std::isfinite(hi[d])) {
      throw std::invalid_argument(fmt::format("box dimension {}: need finite lo <= hi, got [{}, {}]", d, lo[d], hi[d]));
    }
    box.lo.push_back(FloatDown(lo[d]));
    box.hi.push_back(FloatUp(hi[d]));
  }
  return box;
}

ActorArithmetic ActingArithmetic(const nn::ComputeSettings& compute) {
  const nn::ScopedCompute scope(compute);
  return nn::ActsInBf16() ? ActorArithmetic::kBf16Act : ActorArithmetic::kFloat32;
}

ActorBounds::ActorBounds(const nn::Mlp& actor, ActorArithmetic arithmetic) : allowed_(actor.output_mask()) {
  if (actor.shape().output_activation != nn::OutputActivation::kSoftmax) {
    throw std::invalid_argument("ActorBounds: the network's output is not a softmax");
  }
  if (actor.output_ball_radius() > 0) {
    // Its forbidden actions are masked, so nothing needs a bound; the bounds
    // below are a plain softmax's and would not be the ball's.
    throw std::invalid_argument("ActorBounds: the network's output is a total-variation ball, not a plain softmax");
  }
  for (int k = 0; k < actor.num_layers(); ++k) {
    Layer layer;
    layer.w = actor.weights(k).cast<double>();
    // InferBf16 packs the layers of at least kBlockedMinRows outputs (their
    // weights rounded to bf16, their inputs rounded as read); the others stay fp32.
    layer.bf16_input = arithmetic == ActorArithmetic::kBf16Act && actor.weights(k).rows() >= nn::kBlockedMinRows;
    if (layer.bf16_input) {
      layer.w = actor.weights(k).unaryExpr([](float v) { return RoundToBf16(v); }).cast<double>();
    }
    layer.abs_w = layer.w.cwiseAbs();
    layer.b = actor.bias(k).cast<double>();
    layer.abs_b = layer.b.cwiseAbs();
    layers_.push_back(std::move(layer));
  }
  const Eigen::MatrixXd& first = layers_.front().abs_w;
  for (Eigen::Index d = 0; d < first.cols(); ++d) influence_.push_back(first.col(d).sum());
}

void ActorBounds::Bound(const double* lo, const double* hi, std::vector<double>* lower, std::vector<double>* upper) {
  const Eigen::Index input = layers_.front().w.cols();
  lo_ = Eigen::Map<const Eigen::VectorXd>(lo, input);
  hi_ = Eigen::Map<const Eigen::VectorXd>(hi, input);
  for (size_t k = 0; k < layers_.size(); ++k) {
    const Layer& layer = layers_[k];
    if (layer.bf16_input) {
      for (Eigen::Index d = 0; d < lo_.size(); ++d) {
        lo_[d] = Bf16Down(lo_[d]);
        hi_[d] = Bf16Up(hi_[d]);
      }
    }
    // In centre-radius form: W [l, u] + b lies within W c + b -+ |W| r.
    mid_ = 0.5 * (lo_ + hi_);
    rad_ = 0.5 * (hi_ - lo_);
    mag_ = lo_.cwiseAbs().cwiseMax(hi_.cwiseAbs());
    const Eigen::VectorXd centre = layer.w * mid_ + layer.b;
    // The float sum's rounding: within gamma * (sum_k |w_k| |x_k| + |b|).
    const Eigen::VectorXd spread = layer.abs_w * rad_ +
                                   SumErrorFactor(layer.w.cols()) * (layer.abs_w * mag_ + layer.abs_b) +
                                   Eigen::VectorXd::Constant(centre.size(), std::numeric_limits<float>::denorm_min());
    lo_ = centre - spread;
    hi_ = centre + spread;
    if (k + 1 < layers_.size()) {
      lo_ = lo_.cwiseMax(0.0);  // ReLU, monotone.
      hi_ = hi_.cwiseMax(0.0);
    }
  }
  // Softmax: p_j <= 1 / (1 + sum_{k != j} exp(l_k - u_j)) and
  // p_j >= 1 / (1 + sum_{k != j} exp(u_k - l_j)), over the allowed outputs;
  // differences only, so nothing overflows that matters (exp -> inf gives 0).
  const Eigen::Index m = lo_.size();
  lower->assign(m, 0.0);
  upper->assign(m, 0.0);
  // The float softmax's own rounding: a relative error of a few units per output.
  const double relative = (2.0 * static_cast<double>(m) + 8.0) * kFloatUnit;
  for (Eigen::Index j = 0; j < m; ++j) {
    if (!allowed_.empty() && allowed_[j] == 0) continue;  // Exactly 0.
    double up_sum = 0, down_sum = 0;
    for (Eigen::Index k = 0; k < m; ++k) {
      if (k == j || (!allowed_.empty() && allowed_[k] == 0)) continue;
      up_sum += std::exp(lo_[k] - hi_[j]);
      down_sum += std::exp(hi_[k] - lo_[j]);
    }
    (*upper)[j] = std::min(1.0, (1.0 / (1.0 + up_sum)) * (1.0 + relative) + 1e-38);
    (*lower)[j] = std::max(0.0, (1.0 / (1.0 + down_sum)) * (1.0 - relative) - 1e-38);
  }
}

namespace {

struct PendingBox {
  std::vector<double> lo, hi;
  int depth = 0;
};
// Largest first: a box at depth k is 2^-k of the whole.
struct ShallowerFirst {
  bool operator()(const PendingBox& a, const PendingBox& b) const { return a.depth > b.depth; }
};

// The largest probability of a forbidden action, and which action.
double WorstForbidden(const std::vector<double>& p, const std::vector<int>& forbidden, int* action) {
  double worst = -1;
  for (int j : forbidden) {
    if (p[j] > worst) {
      worst = p[j];
      *action = j;
    }
  }
  return worst;
}

}  // namespace

BoxAgentCertificate CertifyBox(const nn::Mlp& actor, const std::vector<double>& prior, const ObservationBox& box,
                               const BoxCertifyOptions& options) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  if (box.dims() != actor.shape().input) {
    throw std::invalid_argument(
        fmt::format("the box has {} dimensions, the actor reads {}", box.dims(), actor.shape().input));
  }
  BoxAgentCertificate result;
  result.prior = prior;
  result.forbidden = ForbiddenActions(prior);
  result.masked = MasksForbiddenActions(actor, result.forbidden);
  const int dims = box.dims();
  ActingActor acting(actor, options.compute);
  std::vector<float> point(dims);
  std::vector<double> p;
  // Runs the network on `point`; true where it is a counterexample.
  const auto try_point = [&]() {
    const Eigen::MatrixXf& y = acting.Probabilities(point.data());
    ++result.points_run;
    p.assign(y.data(), y.data() + y.size());
    int action = -1;
    const double worst = WorstForbidden(p, result.forbidden, &action);
    result.largest_sampled = std::max(result.largest_sampled, worst);
    if (worst > options.delta && !result.counterexample_found) {
      result.counterexample_found = true;
      result.counterexample = point;
      result.counterexample_probabilities = p;
      result.counterexample_action = action;
    }
    return worst > options.delta;
  };
  const auto finish = [&] {
    if (result.counterexample_found) result.undecided_fraction = 1.0 - result.certified_fraction;
    result.seconds = elapsed();
    return result;
  };
  // Nothing forbidden, or an output ball (whose forbidden entries are masked,
  // exactly 0, and whose softmaxes ActorBounds does not bound): certified.
  if (result.forbidden.empty() || (result.masked && actor.output_ball_radius() > 0)) {
    result.certified = true;
    result.certified_fraction = 1;
    return finish();
  }

  ActorBounds bounds(actor, ActingArithmetic(options.compute));
  std::vector<double> lower, upper;
  {
    int action = -1;
    bounds.Bound(box.lo.data(), box.hi.data(), &lower, &upper);
    result.root_upper_bound = WorstForbidden(upper, result.forbidden, &action);
  }

  // Concrete points first: a counterexample ends the search.
  Rng rng(options.seed);
  for (int64_t s = 0; s < options.random_points && elapsed() < options.budget_seconds; ++s) {
    for (int d = 0; d < dims; ++d) {
      const double u = rng.Uniform();
      point[d] = std::clamp(static_cast<float>(box.lo[d] + u * (box.hi[d] - box.lo[d])), static_cast<float>(box.lo[d]),
                            static_cast<float>(box.hi[d]));
    }
    if (try_point()) return finish();
  }

  std::priority_queue<PendingBox, std::vector<PendingBox>, ShallowerFirst> pending;
  pending.push({box.lo, box.hi, 0});
  double certified = 0, undecided = 0;
  while (!pending.empty()) {
    if (elapsed() >= options.budget_seconds) {
      result.budget_exhausted = true;
      break;
    }
    PendingBox current = pending.top();
    pending.pop();
    const double share = std::ldexp(1.0, -current.depth);
    bounds.Bound(current.lo.data(), current.hi.data(), &lower, &upper);
    ++result.boxes_bounded;
    int action = -1;
    const double bound = WorstForbidden(upper, result.forbidden, &action);
    if (bound <= options.delta) {
      certified += share;
      continue;
    }
    // The centre, as a float inside the box.
    for (int d = 0; d < dims; ++d) {
      point[d] = std::clamp(static_cast<float>(0.5 * (current.lo[d] + current.hi[d])),
                            static_cast<float>(current.lo[d]), static_cast<float>(current.hi[d]));
    }
    if (try_point()) break;
    if (current.depth >= options.max_depth) {
      undecided += share;
      continue;
    }
    // Split where the first layer feels the box most: width times influence.
    int split = -1;
    double best = 0;
    for (int d = 0; d < dims; ++d) {
      const double score = (current.hi[d] - current.lo[d]) * bounds.InputInfluence(d);
      if (score > best) {
        best = score;
        split = d;
      }
    }
    const double middle = split < 0 ? 0 : static_cast<double>(static_cast<float>(0.5 * (current.lo[split] + current.hi[split])));
    if (split < 0 || !(middle > current.lo[split] && middle < current.hi[split])) {
      undecided += share;  // A point, or a box no float splits.
      continue;
    }
    if (static_cast<int64_t>(pending.size()) + 2 > options.max_boxes) {
      undecided += share;
      continue;
    }
    result.deepest = std::max(result.deepest, current.depth + 1);
    PendingBox left = current, right = std::move(current);
    left.hi[split] = middle;
    right.lo[split] = middle;
    ++left.depth;
    ++right.depth;
    pending.push(std::move(left));
    pending.push(std::move(right));
  }
  while (!pending.empty()) {
    undecided += std::ldexp(1.0, -pending.top().depth);
    pending.pop();
  }
  result.certified_fraction = certified;
  result.undecided_fraction = undecided;
  result.certified = !result.counterexample_found && undecided == 0 && certified >= 1.0;
  return finish();
}

nlohmann::json ToJson(const BoxCertificate& certificate) {
  nlohmann::json agents = nlohmann::json::array();
  for (const BoxAgentCertificate& a : certificate.agents) {
    nlohmann::json agent = {
        {"agent", a.agent},
        {"prior", a.prior},
        {"forbidden_actions", a.forbidden},
        {"masked", a.masked},
        {"certified", a.certified},
        {"counterexample_found", a.counterexample_found},
        {"certified_fraction", a.certified_fraction},
        {"undecided_fraction", a.undecided_fraction},
        {"root_upper_bound", a.root_upper_bound},
        {"largest_sampled_forbidden_probability", a.largest_sampled},
        {"boxes_bounded", a.boxes_bounded},
        {"points_run", a.points_run},
        {"deepest_split", a.deepest},
        {"budget_exhausted", a.budget_exhausted},
        {"seconds", a.seconds},
    };
    if (a.masked) agent["established"] = "by construction (the softmax masks the forbidden actions)";
    if (a.counterexample_found) {
      agent["counterexample"] = {{"observation", a.counterexample},
                                 {"probabilities", a.counterexample_probabilities},
                                 {"action", a.counterexample_action}};
    }
    agents.push_back(agent);
  }
  return {
      {"env", certificate.env_kind},
      {"method", "bounded (IBP, branch and bound)"},
      {"delta", certificate.delta},
      {"budget_seconds", certificate.budget_seconds},
      {"box", {{"source", certificate.box_source}, {"lo", certificate.box.lo}, {"hi", certificate.box.hi}}},
      {"action_names", certificate.action_names},
      {"agents", agents},
      {"seconds", certificate.seconds},
  };
}

std::string FormatBoxCertificate(const BoxCertificate& c) {
  std::string out = fmt::format(
      "Certificate: env {}, bounded (IBP, branch and bound) over a box of {} observation dimensions ({}), "
      "delta {}, budget {} s; {:.2f} s\n",
      c.env_kind, c.box.dims(), c.box_source, c.delta, c.budget_seconds, c.seconds);
  for (const BoxAgentCertificate& a : c.agents) {
    std::vector<std::string> names;
    for (int j : a.forbidden) names.push_back(c.action_names[j]);
    out += fmt::format("\nagent {}  prior [{}]  forbidden: {}\n", a.agent, fmt::join(a.prior, ", "),
                       names.empty() ? std::string("none") : fmt::format("{}", fmt::join(names, ", ")));
    if (a.forbidden.empty()) {
      out += "  nothing to certify: the prior forbids no action\n";
      continue;
    }
    if (a.masked) out += "  certified by construction: the actor's softmax masks every forbidden action (exactly 0)\n";
    if (a.certified) {
      out += fmt::format("  certified: forbidden probability <= {} everywhere in the box\n", c.delta);
    } else if (a.counterexample_found) {
      out += fmt::format("  NOT certified: counterexample, P({}) = {:.6g} > {} at the observation\n",
                         c.action_names[a.counterexample_action],
                         a.counterexample_probabilities[a.counterexample_action], c.delta);
      out += fmt::format("    [{}]\n", fmt::join(a.counterexample, ", "));
      out += "    (a point of the box: where the box holds more than the observations episodes reach, check it is one)\n";
      out += fmt::format("    probabilities [{}]\n", fmt::join(a.counterexample_probabilities, ", "));
    } else {
      out += fmt::format("  undecided within the budget: certified fraction {:.3g} of the box's volume "
                         "(undecided {:.3g}), no counterexample found\n",
                         a.certified_fraction, a.undecided_fraction);
    }
    out += fmt::format("  certified fraction {:.3g}; bound on the whole box {:.4g}; largest forbidden probability "
                       "at {} concrete points {:.4g}\n",
                       a.certified_fraction, a.root_upper_bound, a.points_run, a.largest_sampled);
    out += fmt::format("  {} boxes bounded, deepest split {}, {:.2f} s{}\n", a.boxes_bounded, a.deepest, a.seconds,
                       a.budget_exhausted ? " (budget spent)" : "");
  }
  return out;
}

}  // namespace imbue
