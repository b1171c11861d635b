//! The pre-trained GP of Wang, Kim and Kaelbling (2018): one kernel (σ_f², ℓ, σₙ²) fitted across
//! the training mechanisms by the summed marginal likelihood of their residuals under a prior
//! mean, normally the no-image network (`network.blind`), so that mean and kernel are learned
//! from the same L mechanisms as the image prior, without the image. Used by `articulate
//! pretrain-kernel` and by the protocol's `pretrained-gp` rows.

use super::ExperimentError;
use crate::action::PolicyType;
use crate::config::Config;
use crate::gp::hyper::{self, FitData, MeanModel};
use crate::gp::{Kernel, PretrainedKernel, PriorMean};
use crate::prior::NetworkPrior;
use crate::prior::dataset::Dataset;
use crate::prior::network::PriorNet;

/// The fitted kernel and what it was fitted on.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedKernel {
    pub kernel: PretrainedKernel,
    /// Mechanisms with at least one interaction of the domain's policy type, and those interactions.
    pub mechanisms: usize,
    pub interactions: usize,
    /// The summed log marginal likelihood (with the hyperpriors) per interaction.
    pub log_likelihood_per_point: f64,
}

/// Fits the shared kernel to `ds`'s matched interactions, as residuals of `net`'s prior on
/// each mechanism's image (the inputs on the GP's own coordinates and seam).
pub fn fit_shared_kernel(ds: &Dataset, net: &PriorNet, config: &Config) -> Result<SharedKernel, ExperimentError> {
    let policy = PolicyType::matched(ds.domain);
    let reference = Kernel::for_policy(policy, &config.gp);
    let ranges: Vec<f64> = policy.bounds(&config.actions).iter().map(|b| b[1] - b[0]).collect();
    let priors = ds.images.iter().map(|image| NetworkPrior::new(net, policy, image, config)).collect::<Result<Vec<_>, _>>()?;
    let mut tasks: Vec<(Vec<f64>, Vec<f64>)> = vec![(vec![], vec![]); ds.mechanisms.len()];
    for s in ds.samples.iter().filter(|s| s.policy == policy) {
        let task = &mut tasks[s.mechanism];
        task.0.extend(&s.params);
        task.1.push(s.net_motion - priors[s.mechanism].mean(&s.params));
    }
    tasks.retain(|t| !t.1.is_empty());
    let data: Vec<FitData> = tasks
        .iter()
        .map(|(x, r)| FitData { x, targets: r, ranges: &ranges, seam: reference.seam, mean: MeanModel::Zero, prior: &[] })
        .collect();
    let fitted = hyper::fit_shared(&data, &config.gp.fit, &reference)?;
    let interactions = data.iter().map(|d| d.targets.len()).sum::<usize>();
    let k = fitted.kernel;
    Ok(SharedKernel {
        kernel: PretrainedKernel { signal_variance: k.signal_variance, length_scales: k.length_scales, noise_variance: k.noise_variance },
        mechanisms: data.len(),
        interactions,
        log_likelihood_per_point: -fitted.loss,
    })
}
