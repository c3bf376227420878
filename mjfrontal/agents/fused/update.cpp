// DoubleDQN's fused update (mjfrontal/agents/dqn.py) as one call: the double-Q target on a worker thread
// beside the training forward, the running-statistics commit, the backward with the upper convs' weight
// gradients on the worker. The same ATen ops with the same arguments, in the same order, and the same
// block.cpp kernels as the Python path (fused/training.py, DoubleDQN._td_job), so the same bits: what goes
// is the interpreter between the ops, ~1 ms an update on this network, and the GIL the two threads shared.
// A torch C++ extension (torch.utils.cpp_extension), compiled with block.cpp on first use.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/library.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <thread>

extern "C" {  // block.cpp
void mjf_forward_train_f32(const float*, int, int, int, int, const float*, const float*, float, float*, float*,
                           float*, float*, uint16_t*);
void mjf_forward_train_bf16(const uint16_t*, int, int, int, int, const float*, const float*, float, uint16_t*,
                            float*, float*, float*, uint16_t*);
void mjf_backward_train_f32(const float*, const float*, const uint16_t*, int, int, int, int, const float*,
                            const float*, const float*, float*, float*, float*);
void mjf_backward_train_bf16(const uint16_t*, const uint16_t*, const uint16_t*, int, int, int, int, const float*,
                             const float*, const float*, uint16_t*, float*, float*);
void mjf_pool_relu_f32(const float*, int, int, int, int, float*);
void mjf_pool_relu_bf16(const uint16_t*, int, int, int, int, uint16_t*);
void mjf_conv_weights_f32(const float*, const float*, int, int, int, int, const float*, const float*,
                          const float*, const float*, float, float*, float*);
void mjf_conv_weights_bf16(const float*, const float*, int, int, int, int, const float*, const float*,
                           const float*, const float*, float, uint16_t*, uint16_t*);
int mjf_images_to_s2d_f32(const uint8_t*, int, int, int, int, float, float*);
int mjf_images_to_s2d_bf16(const uint8_t*, int, int, int, int, float, uint16_t*);
void mjf_rmsprop_step(int, float* const*, const float* const*, float* const*, const long*, float, float, float, float);
}

namespace {

using at::Tensor;
constexpr auto kCL = at::MemoryFormat::ChannelsLast;

template <typename T>
T* ptr(const Tensor& t) { return reinterpret_cast<T*>(t.data_ptr()); }
bool bf16(const Tensor& t) { return t.scalar_type() == at::kBFloat16; }

// One long-lived thread running submitted jobs in order (the Python path's ThreadPoolExecutor(1)).
class Worker {
  public:
    Worker() : thread_([this] { run(); }) {}
    template <typename F>
    auto submit(F f) -> std::future<decltype(f())> {
        auto task = std::make_shared<std::packaged_task<decltype(f())()>>(std::move(f));
        auto result = task->get_future();
        {
            std::lock_guard<std::mutex> lock(mutex_);
            jobs_.emplace_back([task] { (*task)(); });
        }
        ready_.notify_one();
        return result;
    }

  private:
    void run() {
        at::init_num_threads();  // what torch's own threads do first: its intra-op setting applies here too
        for (;;) {
            std::function<void()> job;
            {
                std::unique_lock<std::mutex> lock(mutex_);
                ready_.wait(lock, [this] { return !jobs_.empty(); });
                job = std::move(jobs_.front());
                jobs_.pop_front();
            }
            at::NoGradGuard no_grad;
            job();
        }
    }
    std::mutex mutex_;
    std::condition_variable ready_;
    std::deque<std::function<void()>> jobs_;
    std::thread thread_;
};

Worker& worker() {
    static Worker* w = new Worker();  // never destroyed: the thread sleeps on until the process ends
    return *w;
}

// fused.images_to_nhwc(x, dtype, 1 / 255, s2d=True)
Tensor images_s2d(const Tensor& u8, at::ScalarType dtype) {
    Tensor x = u8.contiguous();
    const int n = x.size(0), c = x.size(1), h = x.size(2), w = x.size(3);
    Tensor out = at::empty({n, 12, h / 2, w / 2}, at::TensorOptions().dtype(dtype).memory_format(kCL));
    const float scale = float(1.0 / 255);
    if (dtype == at::kBFloat16)
        mjf_images_to_s2d_bf16(ptr<uint8_t>(x), n, c, h, w, scale, ptr<uint16_t>(out));
    else
        mjf_images_to_s2d_f32(ptr<uint8_t>(x), n, c, h, w, scale, ptr<float>(out));
    return out;
}

// images_s2d of rows `rows` of `all` (a replay buffer's (n, 3, H, W) images), gathered as converted:
// the kernel is elementwise, so image by image gives the batch call's values.
Tensor images_s2d(const Tensor& all, const Tensor& rows, at::ScalarType dtype) {
    TORCH_CHECK(all.is_contiguous() && all.dim() == 4 && all.size(1) == 3, "expected contiguous (n, 3, H, W) images");
    const int n = rows.numel(), c = all.size(1), h = all.size(2), w = all.size(3);
    Tensor out = at::empty({n, 12, h / 2, w / 2}, at::TensorOptions().dtype(dtype).memory_format(kCL));
    const float scale = float(1.0 / 255);
    const long in_size = long(c) * h * w, out_size = long(12) * (h / 2) * (w / 2);
    const int64_t* r = rows.data_ptr<int64_t>();
    for (int i = 0; i < n; ++i) {
        TORCH_CHECK(r[i] >= 0 && r[i] < all.size(0), "row ", r[i], " is outside the ", all.size(0), " images");
        const uint8_t* src = ptr<uint8_t>(all) + r[i] * in_size;
        if (dtype == at::kBFloat16)
            mjf_images_to_s2d_bf16(src, 1, c, h, w, scale, ptr<uint16_t>(out) + i * out_size);
        else
            mjf_images_to_s2d_f32(src, 1, c, h, w, scale, ptr<float>(out) + i * out_size);
    }
    return out;
}

// One conv block's modules, from the flat list the Python side passes (DoubleDQN._native_params).
struct Block {
    Tensor weight, bias, gamma, beta, running_mean, running_var, num_batches_tracked;
    int stride;
};

// fused.conv_weights(conv, dtype, s2d, bn if fold else None)
std::pair<Tensor, Tensor> conv_weights(const Block& b, at::ScalarType dtype, bool s2d, bool fold, double eps) {
    Tensor w = b.weight.detach().contiguous(kCL);
    const int o = w.size(0), i = w.size(1), k = w.size(2);
    auto opts = at::TensorOptions().dtype(dtype);
    Tensor w_out = s2d ? at::empty({o, 12, 3, 3}, opts.memory_format(kCL)) : at::empty(w.sizes(), opts.memory_format(kCL));
    Tensor b_out = at::empty({o}, opts);
    Tensor bias = b.bias.detach().contiguous();
    Tensor stats[4];
    const float* sp[4] = {nullptr, nullptr, nullptr, nullptr};
    if (fold) {
        const Tensor* src[4] = {&b.gamma, &b.beta, &b.running_mean, &b.running_var};
        for (int j = 0; j < 4; ++j) {
            stats[j] = src[j]->detach().to(at::kFloat).contiguous();
            sp[j] = ptr<float>(stats[j]);
        }
    }
    const float e = fold ? float(eps) : 0.0f;
    if (dtype == at::kBFloat16)
        mjf_conv_weights_bf16(ptr<float>(w), ptr<float>(bias), o, k, i, s2d, sp[0], sp[1], sp[2], sp[3], e,
                              ptr<uint16_t>(w_out), ptr<uint16_t>(b_out));
    else
        mjf_conv_weights_f32(ptr<float>(w), ptr<float>(bias), o, k, i, s2d, sp[0], sp[1], sp[2], sp[3], e,
                             ptr<float>(w_out), ptr<float>(b_out));
    return {w_out, b_out};
}

Tensor pooled_like(const Tensor& y, at::ScalarType dtype) {
    return at::empty({y.size(0), y.size(1), y.size(2) / 2, y.size(3) / 2},
                     at::TensorOptions().dtype(dtype).memory_format(kCL));
}

// fused.pool_relu
Tensor pool_relu(const Tensor& y_in) {
    Tensor y = y_in.contiguous(kCL);
    Tensor out = pooled_like(y, y.scalar_type());
    const int n = y.size(0), c = y.size(1), h = y.size(2), w = y.size(3);
    if (bf16(y))
        mjf_pool_relu_bf16(ptr<uint16_t>(y), n, h, w, c, ptr<uint16_t>(out));
    else
        mjf_pool_relu_f32(ptr<float>(y), n, h, w, c, ptr<float>(out));
    return out;
}

// flatten_maps in dqn.py
Tensor flatten_maps(const Tensor& x) { return x.to(at::kFloat).permute({0, 2, 3, 1}).flatten(1); }

// TableIExtractor.inference with folded weights, then the dense layers (nn.Linear is at::linear)
Tensor inference(Tensor x, const std::vector<std::pair<Tensor, Tensor>>& folded, const std::vector<Tensor>& dense) {
    for (size_t i = 0; i < folded.size(); ++i) {
        const auto& [w, b] = folded[i];
        x = pool_relu(at::conv2d(x, w, b, {1, 1}));  // block 0 is the space-to-depth form: stride 1 too
    }
    x = flatten_maps(x);
    const size_t layers = dense.size() / 2;
    for (size_t i = 0; i < layers; ++i) {
        x = at::linear(x, dense[2 * i], dense[2 * i + 1]);
        if (i + 1 < layers) x = at::relu(x);
    }
    return x;
}

std::vector<Tensor> conv_backward(const Tensor& dy, const Tensor& x, const Tensor& w, int stride,
                                  std::array<bool, 3> mask) {
    c10::optional<at::IntArrayRef> bias_sizes;
    std::vector<int64_t> sizes{w.size(0)};
    if (mask[2]) bias_sizes = at::IntArrayRef(sizes);
    auto [dx, dw, db] = at::convolution_backward(dy, x, w, bias_sizes, {stride, stride}, {0, 0}, {1, 1}, false,
                                                 {0, 0}, 1, mask);
    return {dx, dw, db};
}

// _set_grad in fused/training.py, for a parameter without a gradient yet
Tensor as_grad(const Tensor& param, const Tensor& grad) {
    return grad.to(param.scalar_type()).contiguous(grad.dim() == 4 ? kCL : at::MemoryFormat::Contiguous);
}

// _s2d_weight_grad in fused/training.py
Tensor s2d_weight_grad(const Tensor& g) {
    const int64_t o = g.size(0);
    using at::indexing::Slice;
    return g.reshape({o, 2, 2, 3, 3, 3}).permute({0, 3, 4, 1, 5, 2}).reshape({o, 3, 6, 6})
        .index({Slice(), Slice(), Slice(0, 5), Slice(0, 5)});
}

struct Saved {
    Tensor x, w, y, slots, mean, var, invstd;
    int stride;
};

// FusedRMSprop.step over params with these gradients and state (square averages, step counts).
void rmsprop_step(const std::vector<Tensor>& params, const std::vector<Tensor>& grads_in,
                  const std::vector<Tensor>& square_avgs, const std::vector<Tensor>& steps, double lr, double alpha,
                  double eps) {
    const int n = params.size();
    std::vector<Tensor> grads(n);
    std::vector<float*> p(n), sa(n);
    std::vector<const float*> g(n);
    std::vector<long> sizes(n);
    for (int i = 0; i < n; ++i) {
        TORCH_CHECK(square_avgs[i].strides() == params[i].strides(), "square_avg and parameter layouts differ");
        grads[i] = grads_in[i].strides() == params[i].strides() ? grads_in[i] : at::empty_like(params[i]).copy_(grads_in[i]);
        p[i] = ptr<float>(params[i]);
        sa[i] = ptr<float>(square_avgs[i]);
        g[i] = ptr<float>(grads[i]);
        sizes[i] = params[i].numel();
    }
    mjf_rmsprop_step(n, p.data(), g.data(), sa.data(), sizes.data(), float(lr), float(alpha), float(1.0 - alpha),
                     float(eps));
    for (int i = 0; i < n; ++i) {
        steps[i].add_(1.0);
        // written outside torch: tell autograd and the caches keyed on tensor versions
        params[i].unsafeGetTensorImpl()->bump_version();
        square_avgs[i].unsafeGetTensorImpl()->bump_version();
    }
}

// update(...) -> [loss, dW/db of each conv, dgamma/dbeta of each batch norm, dW/db of each dense layer]
// in the order of `online` (Block fields weight, bias, gamma, beta per block, then the dense pairs).
// With `square_avgs` (FusedRMSprop's state, in that order too) the optimizer step is taken here as well.
// `observations`, `next_observations`: the replay buffer's images (n, 3, H, W), of which `inds` are the batch
// and `missing` the target cache's entries to evaluate.
std::vector<Tensor> update(const Tensor& observations, const Tensor& next_observations, const Tensor& actions,
                           const Tensor& rewards, const Tensor& dones, const Tensor& inds, const Tensor& missing,
                           Tensor tq, std::vector<Tensor> online, std::vector<Tensor> target, Tensor stats,
                           double gamma, double huber_delta, double bn_eps, double bn_momentum, bool conv_bf16,
                           bool threaded, std::vector<Tensor> square_avgs, std::vector<Tensor> steps, double lr,
                           double alpha, double rms_eps) {
    at::NoGradGuard no_grad;
    const at::ScalarType dtype = conv_bf16 ? at::kBFloat16 : at::kFloat;
    std::vector<Block> blocks;
    for (int i = 0; i < 3; ++i) {
        const Tensor* t = &online[7 * i];
        blocks.push_back({t[0], t[1], t[2], t[3], t[4], t[5], t[6], 1});
    }
    std::vector<Tensor> dense(online.begin() + 21, online.end());

    // The double-Q target (DoubleDQN._td_job): the target cache's missing entries, the online network's
    // inference weights folded from the running statistics as they are before this update's forward.
    auto td_job = [&]() -> Tensor {
        if (missing.numel() > 0) {
            std::vector<std::pair<Tensor, Tensor>> tfold;
            for (int i = 0; i < 3; ++i) tfold.emplace_back(target[2 * i], target[2 * i + 1]);
            std::vector<Tensor> tdense(target.begin() + 6, target.end());
            Tensor q = inference(images_s2d(next_observations, missing, dtype), tfold, tdense).to(at::kFloat);
            tq.index_put_({missing}, q);
        }
        Tensor next_q_target = tq.index({inds});
        std::vector<std::pair<Tensor, Tensor>> folded;
        for (int i = 0; i < 3; ++i) folded.push_back(conv_weights(blocks[i], dtype, i == 0, true, bn_eps));
        Tensor next_actions = inference(images_s2d(next_observations, inds, dtype), folded, dense).argmax(1, true);
        Tensor next_q = next_q_target.to(at::kFloat).gather(1, next_actions);
        return rewards + at::rsub(dones, 1) * gamma * next_q;
    };
    std::future<Tensor> pending;
    Tensor target_q;
    if (threaded)
        pending = worker().submit(td_job);
    else
        target_q = td_job();

    // The training forward (ConvBlocksTraining.forward, DenseTraining.forward), batch statistics.
    std::vector<Saved> saved;
    Tensor x = images_s2d(observations, inds, dtype);
    for (int i = 0; i < 3; ++i) {
        auto [w, b] = conv_weights(blocks[i], dtype, i == 0, false, bn_eps);
        Tensor y = at::conv2d(x, w, b, {1, 1}).contiguous(kCL);
        const int n = y.size(0), c = y.size(1), h = y.size(2), wd = y.size(3);
        Tensor out = pooled_like(y, y.scalar_type());
        Tensor slots = at::empty(out.sizes(), at::TensorOptions().dtype(at::kShort).memory_format(kCL));
        Tensor mean = at::empty({c}), var = at::empty({c}), invstd = at::empty({c});
        Tensor g = blocks[i].gamma.detach().to(at::kFloat).contiguous();
        Tensor be = blocks[i].beta.detach().to(at::kFloat).contiguous();
        if (bf16(y))
            mjf_forward_train_bf16(ptr<uint16_t>(y), n, h, wd, c, ptr<float>(g), ptr<float>(be), float(bn_eps),
                                   ptr<uint16_t>(out), ptr<float>(mean), ptr<float>(var), ptr<float>(invstd),
                                   ptr<uint16_t>(slots));
        else
            mjf_forward_train_f32(ptr<float>(y), n, h, wd, c, ptr<float>(g), ptr<float>(be), float(bn_eps),
                                  ptr<float>(out), ptr<float>(mean), ptr<float>(var), ptr<float>(invstd),
                                  ptr<uint16_t>(slots));
        saved.push_back({x, w, y, slots, mean, var, invstd, 1});
        x = out;
    }
    const auto maps = x.sizes().vec();
    std::vector<Tensor> inputs;
    Tensor h = flatten_maps(x);
    const size_t layers = dense.size() / 2;
    for (size_t i = 0; i < layers; ++i) {
        inputs.push_back(h);
        h = at::addmm(dense[2 * i + 1], h, dense[2 * i].t());
        if (i + 1 < layers) h = at::relu(h);
    }
    Tensor q_all = h;
    if (threaded) target_q = pending.get();

    // commit_running_stats: after the target job folded the old ones
    for (int i = 0; i < 3; ++i) {
        const Block& b = blocks[i];
        const int64_t count = saved[i].y.numel() / saved[i].y.size(1);
        b.num_batches_tracked.add_(1);
        b.running_mean.lerp_(saved[i].mean, bn_momentum);
        b.running_var.lerp_(saved[i].var * (double(count) / double(std::max<int64_t>(count - 1, 1))), bn_momentum);
    }

    // DoubleDQN._fused_backward: Huber loss and gather, then the dense and conv stacks
    Tensor q = q_all.gather(1, actions);
    Tensor loss = at::huber_loss(q, target_q, at::Reduction::Mean, huber_delta);
    Tensor grad_q = at::huber_loss_backward(at::ones_like(loss), q, target_q, at::Reduction::Mean, huber_delta);
    Tensor grad = at::zeros_like(q_all).scatter_add_(1, actions, grad_q);
    std::vector<Tensor> dense_grads(dense.size());
    for (size_t i = layers; i-- > 0;) {
        const Tensor& weight = dense[2 * i];
        dense_grads[2 * i] = as_grad(weight, grad.t().mm(inputs[i]));
        dense_grads[2 * i + 1] = as_grad(dense[2 * i + 1], grad.sum(0));
        grad = grad.mm(weight);
        if (i > 0) grad = at::threshold_backward(grad, inputs[i], 0);
    }
    grad = grad.reshape({maps[0], maps[2], maps[3], maps[1]}).permute({0, 3, 1, 2});

    std::vector<Tensor> conv_grads(12);
    std::future<std::vector<Tensor>> weight_jobs[3];
    std::vector<Tensor> first;
    for (int i = 2; i >= 0; --i) {
        const Saved& s = saved[i];
        const Block& b = blocks[i];
        Tensor gout = grad.to(s.y.scalar_type()).contiguous(kCL);
        const int n = s.y.size(0), c = s.y.size(1), hh = s.y.size(2), wd = s.y.size(3);
        Tensor dy = at::empty_like(s.y, kCL), dgamma = at::empty({c}), dbeta = at::empty({c});
        Tensor g = b.gamma.detach().to(at::kFloat).contiguous();
        if (bf16(s.y))
            mjf_backward_train_bf16(ptr<uint16_t>(s.y), ptr<uint16_t>(gout), ptr<uint16_t>(s.slots), n, hh, wd, c,
                                    ptr<float>(g), ptr<float>(s.mean), ptr<float>(s.invstd), ptr<uint16_t>(dy),
                                    ptr<float>(dgamma), ptr<float>(dbeta));
        else
            mjf_backward_train_f32(ptr<float>(s.y), ptr<float>(gout), ptr<uint16_t>(s.slots), n, hh, wd, c,
                                   ptr<float>(g), ptr<float>(s.mean), ptr<float>(s.invstd), ptr<float>(dy),
                                   ptr<float>(dgamma), ptr<float>(dbeta));
        conv_grads[4 * i + 2] = as_grad(b.gamma, dgamma);
        conv_grads[4 * i + 3] = as_grad(b.beta, dbeta);
        if (threaded && i > 0) {
            Tensor x_i = s.x, w_i = s.w;
            int stride = s.stride;
            weight_jobs[i] = worker().submit([dy, x_i, w_i, stride] {
                return conv_backward(dy, x_i, w_i, stride, {false, true, true});
            });
        } else {
            auto r = conv_backward(dy, s.x, s.w, s.stride, {false, true, true});
            if (i == 0) first = r; else { conv_grads[4 * i] = as_grad(b.weight, r[1]); conv_grads[4 * i + 1] = as_grad(b.bias, r[2]); }
        }
        if (i > 0) grad = conv_backward(dy, s.x, s.w, s.stride, {true, false, false})[0];
    }
    conv_grads[0] = as_grad(blocks[0].weight, s2d_weight_grad(first[1]));
    conv_grads[1] = as_grad(blocks[0].bias, first[2]);
    for (int i = 1; i < 3; ++i)
        if (weight_jobs[i].valid()) {
            auto r = weight_jobs[i].get();
            conv_grads[4 * i] = as_grad(blocks[i].weight, r[1]);
            conv_grads[4 * i + 1] = as_grad(blocks[i].bias, r[2]);
        }

    stats.add_(at::stack({loss, std::get<0>(q_all.max(1)).mean(), at::ones({})}));
    std::vector<Tensor> result{loss};
    result.insert(result.end(), conv_grads.begin(), conv_grads.end());
    result.insert(result.end(), dense_grads.begin(), dense_grads.end());
    if (!square_avgs.empty()) {
        std::vector<Tensor> params;
        for (const Block& b : blocks) params.insert(params.end(), {b.weight, b.bias, b.gamma, b.beta});
        params.insert(params.end(), dense.begin(), dense.end());
        rmsprop_step(params, {result.begin() + 1, result.end()}, square_avgs, steps, lr, alpha, rms_eps);
    }
    return result;
}

// TableIExtractor.inference then the Q head on uint8 observations: the online network's greedy actions
Tensor q_values(const Tensor& obs, std::vector<Tensor> online, double bn_eps, bool conv_bf16) {
    at::NoGradGuard no_grad;
    const at::ScalarType dtype = conv_bf16 ? at::kBFloat16 : at::kFloat;
    std::vector<std::pair<Tensor, Tensor>> folded;
    for (int i = 0; i < 3; ++i) {
        const Tensor* t = &online[7 * i];
        folded.push_back(conv_weights({t[0], t[1], t[2], t[3], t[4], t[5], t[6], 1}, dtype, i == 0, true, bn_eps));
    }
    return inference(images_s2d(obs, dtype), folded, {online.begin() + 21, online.end()});
}

}  // namespace

TORCH_LIBRARY(mjfrontal, m) {
    m.def("q_values(Tensor obs, Tensor[] online, float bn_eps, bool conv_bf16) -> Tensor", q_values);
    m.def("dqn_update(Tensor observations, Tensor next_observations, Tensor actions, Tensor rewards, Tensor dones, "
          "Tensor inds, Tensor missing, Tensor tq, Tensor[] online, Tensor[] target, Tensor stats, "
          "float gamma, float huber_delta, float bn_eps, float bn_momentum, bool conv_bf16, bool threaded, "
          "Tensor[] square_avgs, Tensor[] steps, float lr, float alpha, float rms_eps) -> Tensor[]",
          update);
}
