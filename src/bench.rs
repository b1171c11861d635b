//! `articulate bench`: timings of the hot paths, printed as one JSON object.

use anyhow::Result;
use articulate::action::{Action, PolicyType};
use articulate::agent::{AgentKind, Session};
use articulate::config::Config;
use articulate::gp::{Acquisition, CandidateSet, Gp, GridValues, Kernel, PriorMean, SearchOptions, ZeroPrior, decide};
use articulate::mechanism::{Mechanism, MechanismKind, rng_for};
use articulate::render::ContextRenderer;
use articulate::sim::{self, Interaction};
use rand::Rng;
use serde_json::{Map, Value, json};
use std::path::PathBuf;
use std::time::Instant;

use articulate::stats::median;

/// A cheap smooth prior, standing in for the network in GP timings.
struct CheapPrior;
impl PriorMean for CheapPrior {
    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let x = &xs[i * dim..(i + 1) * dim];
            *o = 0.05 * (x[0] * 1.3).sin() * x[dim - 1].cos();
        }
    }
    fn mean_and_gradient(&self, x: &[f64], g: &mut [f64]) -> Option<f64> {
        let d = x.len();
        g.fill(0.0);
        g[0] = 0.05 * 1.3 * (x[0] * 1.3).cos() * x[d - 1].cos();
        g[d - 1] += -0.05 * (x[0] * 1.3).sin() * x[d - 1].sin();
        Some(0.05 * (x[0] * 1.3).sin() * x[d - 1].cos())
    }
}

fn physics(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    for kind in [MechanismKind::Slider, MechanismKind::Door] {
        let mut times = Vec::new();
        let mut gt_times = Vec::new();
        let mut steps_total = 0usize;
        let mut time_total = 0.0;
        let mut rng = rng_for(42, 0);
        for seed in 0..100u64 {
            let m = Mechanism::from_seed(kind, seed, config);
            for a in [Action::ground_truth(&m, config), Action::random(PolicyType::matched(kind), &mut rng, &config.actions)] {
                let is_gt = times.len() % 2 == 0;
                let t0 = Instant::now();
                let r = sim::execute(&m, &a, config)?;
                let dt = t0.elapsed().as_secs_f64() * 1e3;
                times.push(dt);
                if is_gt {
                    gt_times.push(dt);
                }
                steps_total += r.steps;
                time_total += dt;
            }
        }
        let name = kind.name();
        out.insert(format!("interaction_{name}_ms"), json!(median(&mut times)));
        out.insert(format!("interaction_{name}_ground_truth_ms"), json!(median(&mut gt_times)));
        out.insert(format!("physics_step_{name}_us"), json!(time_total * 1e3 / steps_total as f64));
    }
    // Building a world alone (every interaction starts from a fresh one).
    let m = Mechanism::from_seed(MechanismKind::Door, 1, config);
    let t0 = Instant::now();
    for _ in 0..1000 {
        std::hint::black_box(Interaction::new(&m, &Action::ground_truth(&m, config), config)?);
    }
    out.insert("world_build_us".into(), json!(t0.elapsed().as_secs_f64() * 1e3));
    Ok(())
}

/// The same slider stepped through bevy_rapier's ECS (`app.update()` per physics step), with
/// the default multi-threaded executor and with every schedule single-threaded.
fn physics_ecs(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    use bevy::ecs::schedule::SingleThreadedExecutor;
    use bevy::prelude::*;
    use bevy_rapier3d::prelude::*;
    for single in [false, true] {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, TransformPlugin, RapierPhysicsPlugin::<NoUserData>::default()));
        app.insert_resource(TimestepMode::Fixed { dt: config.physics.dt as f32, substeps: 1 });
        app.finish();
        app.cleanup();
        {
            let world = app.world_mut();
            let board = world.spawn((Transform::from_xyz(0.0, -0.3, 0.35), RigidBody::Fixed)).id();
            let joint = PrismaticJointBuilder::new(Vec3::X).local_anchor1(Vec3::new(0.0, 0.05, 0.0)).limits([-0.2, 0.2]);
            world.spawn((
                Transform::from_xyz(0.0, -0.25, 0.35),
                RigidBody::Dynamic,
                AdditionalMassProperties::MassProperties(MassProperties {
                    local_center_of_mass: Vec3::ZERO,
                    mass: 0.1,
                    principal_inertia: Vec3::splat(3e-5),
                    ..default()
                }),
                Damping { linear_damping: 10.0, angular_damping: 0.0 },
                ExternalForce { force: Vec3::new(0.3, 0.0, 0.0), torque: Vec3::ZERO },
                Sleeping::disabled(),
                ImpulseJoint::new(board, joint),
            ));
        }
        if single {
            let mut schedules = app.world_mut().resource_mut::<bevy::ecs::schedule::Schedules>();
            for (_, schedule) in schedules.iter_mut() {
                schedule.set_executor(SingleThreadedExecutor::new());
            }
        }
        for _ in 0..20 {
            app.update();
        }
        let n = 2000;
        let t0 = Instant::now();
        for _ in 0..n {
            app.update();
        }
        let key = if single { "physics_step_ecs_single_threaded_us" } else { "physics_step_ecs_us" };
        out.insert(key.into(), json!(t0.elapsed().as_secs_f64() * 1e6 / n as f64));
    }
    Ok(())
}

fn gp(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    let opts = SearchOptions::from_config(config);
    for (policy, tag) in [(PolicyType::Prismatic, "2d"), (PolicyType::Revolute, "3d")] {
        for n in [10usize, 50, 100] {
            for (prior, ptag) in [(&ZeroPrior as &dyn PriorMean, ""), (&CheapPrior as &dyn PriorMean, "_prior")] {
                let mut rng = rng_for(7, n as u64);
                let mut gp = Gp::new(Kernel::for_policy(policy, &config.gp));
                let mut cands = CandidateSet::draw(policy, config.search.candidates_evaluate, &mut rng, &config.actions, prior);
                for _ in 0..n {
                    let a = Action::random(policy, &mut rng, &config.actions);
                    let y = rng.random_range(0.0..0.1);
                    gp.add(&a.params, y - prior.mean(&a.params))?;
                }
                cands.sync(&gp);
                let mut times = Vec::new();
                for _ in 0..15 {
                    let mut c = cands.clone();
                    let t0 = Instant::now();
                    std::hint::black_box(decide(&gp, prior, &mut c, Acquisition::ucb(config), &opts));
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                }
                out.insert(format!("gp_decision_n{n}_{tag}{ptag}_ms"), json!(median(&mut times)));
                // One observation added (Cholesky append + candidate cache row).
                if ptag.is_empty() && n == 100 {
                    let mut times = Vec::new();
                    for _ in 0..15 {
                        let (mut g, mut c) = (gp.clone(), cands.clone());
                        let a = Action::random(policy, &mut rng, &config.actions);
                        let t0 = Instant::now();
                        g.add(&a.params, 0.01)?;
                        c.sync(&g);
                        times.push(t0.elapsed().as_secs_f64() * 1e3);
                    }
                    out.insert(format!("gp_update_n100_{tag}_ms"), json!(median(&mut times)));
                }
            }
        }
    }
    // Heatmap grid: 40 angles × 20 radii of the slider action space, n = 100.
    let mut rng = rng_for(8, 0);
    let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &config.gp));
    for _ in 0..100 {
        let a = Action::random(PolicyType::Prismatic, &mut rng, &config.actions);
        gp.add(&a.params, rng.random_range(0.0..0.1))?;
    }
    let mut xs = Vec::new();
    for i in 0..40 {
        for j in 0..20 {
            xs.push(-std::f64::consts::PI * i as f64 / 39.0);
            xs.push(-0.25 + 0.5 * j as f64 / 19.0);
        }
    }
    let mut times = Vec::new();
    for _ in 0..15 {
        let t0 = Instant::now();
        std::hint::black_box(GridValues::evaluate(&gp, &CheapPrior, &xs, Acquisition::ucb(config)));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    out.insert("gp_grid_n100_ms".into(), json!(median(&mut times)));
    Ok(())
}

/// One decision of each GP agent at n ≈ 100 as the agent makes it in an episode: absorbing
/// the last result (for the fitted agents: the kernel fit, warm-started, with every start at each
/// `gp.fit.restart_every`-th point) and choosing the next action. Steps 91–110 of one session on
/// an evaluation mechanism (the physics is not timed); median and mean (restarts included).
fn agent_decisions(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    for (domain, tag) in [(MechanismKind::Slider, "2d"), (MechanismKind::Door, "3d")] {
        for kind in [AgentKind::GpUcb, AgentKind::GpUcbFitted, AgentKind::CppFitted, AgentKind::Pibo] {
            let m = Mechanism::from_seed(domain, articulate::mechanism::EVAL_SEED_START, config);
            let prior = kind.uses_prior().then(|| std::sync::Arc::new(CheapPrior) as std::sync::Arc<dyn PriorMean>);
            let mut session = Session::new(kind, m, config, prior, config.search.candidates_evaluate)?;
            let (mut action, mut decision) = session.propose();
            let mut times = Vec::new();
            for step in 0..110 {
                let result = sim::execute(&m, &action, config)?;
                let t0 = Instant::now();
                session.observe(result, decision.as_ref())?;
                (action, decision) = session.propose();
                if step >= 90 {
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                }
            }
            let mean = times.iter().sum::<f64>() / times.len() as f64;
            out.insert(format!("agent_decision_n100_{tag}_{}_ms", kind.name()), json!(median(&mut times)));
            out.insert(format!("agent_decision_n100_{tag}_{}_mean_ms", kind.name()), json!(mean));
        }
    }
    Ok(())
}

/// The GP's linear algebra against nalgebra's (issue #14: keep the hand-written kernels only
/// where they are faster). Same kernel, same points; `*_nalgebra` is the dense-matrix version:
/// `DMatrix::cholesky` for a refit, `Cholesky::insert_column` (which copies the whole factor and
/// panics instead of reporting lost definiteness) for an append, `solve_lower_triangular` for a
/// prediction's variance.
fn gp_linalg(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    use nalgebra::{DMatrix, DVector};
    let policy = PolicyType::Revolute;
    let kernel = Kernel::for_policy(policy, &config.gp);
    let diag = kernel.signal_variance + kernel.noise_variance + kernel.jitter;
    let timed = |reps: usize, f: &mut dyn FnMut()| {
        let mut times: Vec<f64> = (0..reps)
            .map(|_| {
                let t0 = Instant::now();
                f();
                t0.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        median(&mut times)
    };
    for n in [50usize, 100, 200] {
        let mut rng = rng_for(9, n as u64);
        let mut gp = Gp::new(kernel.clone());
        for _ in 0..n {
            gp.add(&Action::random(policy, &mut rng, &config.actions).params, rng.random_range(0.0..0.1))?;
        }
        let x_new = Action::random(policy, &mut rng, &config.actions).params;
        let point = |i: usize| if i < n { gp.point(i).to_vec() } else { x_new.clone() };
        let gram = |m: usize| DMatrix::from_fn(m, m, |i, j| if i == j { diag } else { kernel.k(&point(i), &point(j)) });
        let r = DVector::from_column_slice(gp.residuals());
        let reps = if n > 100 { 9 } else { 25 };
        // Refit from scratch (both checked once outside the timing).
        let mut g = gp.clone();
        g.refit()?;
        let chol = gram(n).cholesky().ok_or_else(|| anyhow::anyhow!("nalgebra: the n = {n} kernel matrix is not positive definite"))?;
        out.insert(format!("gp_refit_n{n}_us"), json!(timed(reps, &mut || _ = std::hint::black_box(g.refit().is_ok()))));
        out.insert(
            format!("gp_refit_n{n}_nalgebra_us"),
            json!(timed(reps, &mut || _ = std::hint::black_box(gram(n).cholesky().map(|c| c.solve(&r))))),
        );
        // Append one point (factor row + α).
        let mut times = Vec::new();
        for _ in 0..reps {
            let mut g = gp.clone();
            let t0 = Instant::now();
            g.add(&x_new, 0.01)?;
            times.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        out.insert(format!("gp_append_n{n}_us"), json!(median(&mut times)));
        let col = DVector::from_fn(n + 1, |i, _| if i == n { diag } else { kernel.k(&point(i), &x_new) });
        let mut r1 = r.clone().insert_row(n, 0.01);
        out.insert(
            format!("gp_append_n{n}_nalgebra_us"),
            json!(timed(reps, &mut || {
                let c = chol.insert_column(n, col.clone());
                c.solve_mut(&mut r1);
                std::hint::black_box(&r1);
            })),
        );
        // One prediction (mean and latent variance).
        out.insert(format!("gp_predict_n{n}_us"), json!(timed(reps, &mut || _ = std::hint::black_box(gp.predict(&x_new)))));
        let l = chol.l();
        let alpha = chol.solve(&r);
        out.insert(
            format!("gp_predict_n{n}_nalgebra_us"),
            json!(timed(reps, &mut || {
                let k = DVector::from_fn(n, |i, _| kernel.k(gp.point(i), &x_new));
                let mean = k.dot(&alpha);
                let v = l.solve_lower_triangular(&k).map(|v| kernel.signal_variance - v.norm_squared());
                std::hint::black_box((mean, v));
            })),
        );
    }
    Ok(())
}

/// Context images in the reference style, the realistic style and the realistic style
/// randomised (`render_context_ms`: pipelined, 100 images; `_single_ms`: one at a time).
fn render(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    use articulate::config::{Randomise, RenderStyle};
    let realistic = |randomise: Option<Randomise>| {
        let mut c = config.clone();
        c.render.style = RenderStyle::Realistic;
        c.render.randomise = randomise;
        c
    };
    let styles = [("", config.clone()), ("realistic_", realistic(None)), ("randomised_", realistic(Some(Randomise::default())))];
    for (prefix, config) in &styles {
        let t0 = Instant::now();
        let mut renderer = ContextRenderer::new(config)?;
        let first = Mechanism::from_seed(MechanismKind::Slider, 0, config);
        renderer.render_context(&first)?;
        out.insert(format!("{prefix}render_startup_ms"), json!(t0.elapsed().as_secs_f64() * 1e3));
        let batch: Vec<Mechanism> = (0..50u64)
            .flat_map(|seed| [MechanismKind::Slider, MechanismKind::Door].map(|k| Mechanism::from_seed(k, seed, config)))
            .collect();
        let t0 = Instant::now();
        std::hint::black_box(renderer.render_context_batch(&batch)?);
        out.insert(format!("{prefix}render_context_ms"), json!(t0.elapsed().as_secs_f64() * 1e3 / batch.len() as f64));
        let t0 = Instant::now();
        for m in &batch[..20] {
            std::hint::black_box(renderer.render_context(m)?);
        }
        out.insert(format!("{prefix}render_context_single_ms"), json!(t0.elapsed().as_secs_f64() * 1e3 / 20.0));
    }
    Ok(())
}

/// Training throughput (grouped batching, M = 100 interactions per image) and the CPP set-up
/// cost on one mechanism (encode its image, score 1000 candidates).
fn prior(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    use articulate::prior::NetworkPrior;
    use articulate::prior::dataset::{Dataset, Sample};
    use articulate::prior::network::PriorNet;
    use articulate::prior::train::train;
    let mut renderer = ContextRenderer::new(config)?;
    let mechs: Vec<Mechanism> = (0..10u64).map(|s| Mechanism::from_seed(MechanismKind::Slider, s, config)).collect();
    let images = renderer.render_context_batch(&mechs)?;
    let mut ds = Dataset::new(MechanismKind::Slider, json!({"bench": true}));
    let mut rng = rng_for(3, 0);
    for (k, (m, img)) in mechs.iter().zip(&images).enumerate() {
        ds.mechanisms.push(*m);
        ds.images.push(img.clone());
        for _ in 0..100 {
            let a = Action::random(PolicyType::Prismatic, &mut rng, &config.actions);
            ds.samples.push(Sample {
                mechanism: k,
                policy: PolicyType::Prismatic,
                params: a.params,
                net_motion: rng.random_range(0.0..0.1),
                steps: 100,
                displacement: None,
            });
        }
    }
    let mut c = config.clone();
    (c.training.epochs, c.training.validation_fraction, c.training.device) = (3, 0.0, articulate::config::ComputeDevice::Cpu);
    let mut per_epoch = vec![];
    train(&ds, &c, &mut |e| per_epoch.push(e.samples as f64 / e.seconds))?;
    out.insert("train_samples_per_s".into(), json!(median(&mut per_epoch[1..].to_vec())));
    let net = PriorNet::new(tch::Device::Cpu, config.network.hidden, config.network.kernel_size, config.network.initial_temperature);
    let mut times = vec![];
    for img in &images {
        let t0 = Instant::now();
        let p = NetworkPrior::new(&net, PolicyType::Prismatic, img, config)?;
        let mut r = rng_for(1, 2);
        std::hint::black_box(CandidateSet::draw(PolicyType::Prismatic, config.search.candidates_evaluate, &mut r, &config.actions, &p));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    out.insert("prior_setup_ms".into(), json!(median(&mut times[1..].to_vec())));
    // One image through the inference encoder (plain Rust, the same bytes on every host) and
    // through libtorch's (which training uses), on this host's threads.
    use articulate::prior::network::{image_tensor, normalised_image};
    let encoder = articulate::prior::encoder::ImageEncoder::new(&net)?;
    let (input, tensor) = (normalised_image(&images[0], &config.camera), image_tensor(&images[0], &config.camera).unsqueeze(0));
    let (rows, cols) = (images[0].height as usize, images[0].width as usize);
    let rust = median_ms(12, 2, &mut || std::mem::drop(std::hint::black_box(encoder.encode(&input, rows, cols))));
    let torch = median_ms(12, 2, &mut || std::mem::drop(tch::no_grad(|| std::hint::black_box(net.encode_images(&tensor)))));
    out.insert("prior_encode_rust_ms".into(), json!(rust));
    out.insert("prior_encode_libtorch_ms".into(), json!(torch));
    Ok(())
}

/// The median of `runs` timings of `f` in milliseconds, the first `warm` left out.
fn median_ms(runs: usize, warm: usize, f: &mut dyn FnMut()) -> f64 {
    let mut t = vec![];
    for _ in 0..runs {
        let t0 = Instant::now();
        f();
        t.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    median(&mut t[warm..].to_vec())
}

/// Where a training step's time goes, with the network of the config (`--config` a recipe):
/// one grouped batch of 4 images × 25 actions — the encoder's forward, the whole forward, the
/// backward, the Adam step — and how close the encoder's convolutions come to this CPU's
/// throughput (a 1024² f32 GEMM, libtorch's threads as trainings use them), forward and
/// forward + backward, as a ratio to that GEMM rate.
fn training(config: &Config, out: &mut Map<String, Value>) -> Result<()> {
    use articulate::prior::network::{Architecture, IMAGE_COLS, IMAGE_ROWS, PriorNet};
    use tch::nn::OptimizerConfig;
    use tch::{Device, Kind, Tensor};
    tch::manual_seed(0);
    tch::set_num_threads(config.training.threads.max(1) as i32);
    let arch = Architecture::from_config(&config.network);
    let mut net = PriorNet::build(Device::Cpu, &arch, &config.actions);
    if config.network.normalise_actions {
        net.set_action_normalisation(&config.actions);
    }
    let (images, per) = (4i64, 25i64);
    let x = Tensor::rand([images, 3, IMAGE_ROWS, IMAGE_COLS], (Kind::Float, Device::Cpu));
    let actions = Tensor::rand([images * per, 2], (Kind::Float, Device::Cpu));
    let owner = Tensor::arange(images, (Kind::Int64, Device::Cpu)).repeat_interleave_self_int(per, 0, None);
    let target = Tensor::rand([images * per], (Kind::Float, Device::Cpu)) * 0.1;
    let mut opt = tch::nn::Adam::default().build(&net.vs, 1e-3)?;
    let time = |f: &mut dyn FnMut()| median_ms(25, 5, f);
    let encode = time(&mut || {
        let _ = tch::no_grad(|| std::hint::black_box(net.encode_images(&x)));
    });
    let forward = time(&mut || {
        tch::no_grad(|| {
            let (z, _) = net.encode_images(&x);
            let _ = std::hint::black_box(net.head(PolicyType::Prismatic, &actions, &z.index_select(0, &owner)));
        })
    });
    let loss_of = || {
        let (z, _) = net.encode_images(&x);
        (net.head(PolicyType::Prismatic, &actions, &z.index_select(0, &owner)) - &target).square().mean(Kind::Float)
    };
    let backward = time(&mut || {
        opt.zero_grad();
        loss_of().backward();
    });
    let step = time(&mut || opt.step());
    // The encoder alone, forward and backward (what the convolutions cost a training step).
    let encoder_backward = time(&mut || {
        opt.zero_grad();
        net.encode_images(&x).0.sum(Kind::Float).backward();
    });
    // The same 100 samples as one image × 100 actions (`mechanisms_per_batch = 1`,
    // `interactions_per_mechanism = 100`): the step that encodes each training image once per epoch.
    let (x1, owner1) = (x.narrow(0, 0, 1), Tensor::zeros([images * per], (Kind::Int64, Device::Cpu)));
    let one_image_step = time(&mut || {
        opt.zero_grad();
        let (z, _) = net.encode_images(&x1);
        (net.head(PolicyType::Prismatic, &actions, &z.index_select(0, &owner1)) - &target).square().mean(Kind::Float).backward();
        opt.step();
    });
    // The encoder's multiply-adds: its convolutions over the (pooled) crop, same-padded.
    let pool = arch.image_pool.max(1);
    let (h, w) = ((IMAGE_ROWS - 1 + pool - 1) / pool, (IMAGE_COLS - 1 + pool - 1) / pool);
    let conv_flop = 2.0 * (h * w * arch.encoder_macs_per_pixel()) as f64 * images as f64;
    let a = Tensor::rand([1024, 1024], (Kind::Float, Device::Cpu));
    let gemm = time(&mut || {
        let _ = std::hint::black_box(a.matmul(&a));
    });
    let gemm_gflops = 2.0 * 1024f64.powi(3) / (gemm * 1e-3) / 1e9;
    out.insert("train_batch_encode_ms".into(), json!(encode));
    out.insert("train_batch_forward_ms".into(), json!(forward));
    out.insert("train_batch_forward_backward_ms".into(), json!(backward));
    out.insert("train_batch_adam_step_ms".into(), json!(step));
    out.insert("encoder_conv_gflop_per_batch".into(), json!(conv_flop / 1e9));
    let forward_gflops = conv_flop / (encode * 1e-3) / 1e9;
    // Backward: the input and the weight gradients, each about the forward's multiply-adds.
    let forward_backward_gflops = 3.0 * conv_flop / (encoder_backward * 1e-3) / 1e9;
    out.insert("train_batch_encoder_forward_backward_ms".into(), json!(encoder_backward));
    out.insert("train_step_1x100_ms".into(), json!(one_image_step));
    out.insert("train_step_4x25_ms".into(), json!(backward + step));
    out.insert("encoder_forward_gflops".into(), json!(forward_gflops));
    out.insert("encoder_forward_backward_gflops".into(), json!(forward_backward_gflops));
    out.insert("gemm_1024_gflops".into(), json!(gemm_gflops));
    out.insert("encoder_forward_gemm_ratio".into(), json!(forward_gflops / gemm_gflops));
    out.insert("encoder_forward_backward_gemm_ratio".into(), json!(forward_backward_gflops / gemm_gflops));
    out.insert("training_threads".into(), json!(config.training.threads));
    Ok(())
}

pub fn run(config: &Config, json_out: bool, file: Option<PathBuf>, skip: &[String]) -> Result<()> {
    let mut out = Map::new();
    type Group = (&'static str, fn(&Config, &mut Map<String, Value>) -> Result<()>);
    let groups: [Group; 8] = [
        ("physics", physics),
        ("physics_ecs", physics_ecs),
        ("gp", gp),
        ("agents", agent_decisions),
        ("gp_linalg", gp_linalg),
        ("render", render),
        ("prior", prior),
        ("training", training),
    ];
    for (name, f) in groups {
        if skip.iter().any(|s| s == name) {
            continue;
        }
        tracing::info!("bench: {name}");
        f(config, &mut out)?;
    }
    out.insert("threads".into(), json!(rayon::current_num_threads()));
    out.insert("git_hash".into(), json!(articulate::GIT_HASH));
    let text = serde_json::to_string_pretty(&Value::Object(out.clone()))?;
    if json_out {
        println!("{text}");
    } else {
        for (k, v) in &out {
            println!("{k:32} {v}");
        }
    }
    if let Some(path) = file {
        articulate::fsutil::write_atomic(&path, &text)?;
    }
    Ok(())
}
