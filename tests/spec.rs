//! Behaviour against the reference spec's numbers and the golden fixtures.
//! One test binary (each links bevy and libtorch).

use articulate::action::{Action, PolicyType};
use articulate::config::Config;
use articulate::gp::{Gp, Kernel};
use articulate::mechanism::{DoorParams, Mechanism, MechanismKind, MechanismParams, SliderParams, rng_for};
use articulate::sim::{self, Interaction, MechanismWorld};
use std::f64::consts::PI;
use std::path::PathBuf;

// ---------------------------------------------------------------------------------------------
// GP golden fixtures (scikit-learn)

fn fixture_dir() -> PathBuf {
    match std::env::var_os("ARTICULATE_GP_FIXTURES") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gp"),
    }
}

fn close(got: f64, want: f64, rel: f64, abs: f64) -> bool {
    (got - want).abs() <= abs || (got - want).abs() <= rel * want.abs()
}

fn vec2(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
}

fn vec1(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn gp_fixtures() {
    let dir = fixture_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read GP fixture folder {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no GP fixture (*.json) found in {}", dir.display());
    let mut checked = 0;
    for file in &files {
        let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
        let name = file.file_name().unwrap().to_string_lossy();
        let k = &d["kernel"];
        let kernel = Kernel {
            signal_variance: k["signal_variance"].as_f64().unwrap(),
            length_scales: vec1(&k["length_scales"]),
            noise_variance: k["noise_variance"].as_f64().unwrap(),
            jitter: k["diagonal_jitter"].as_f64().unwrap(),
            seam: articulate::gp::Seam::None,
        };
        let mut gp = Gp::new(kernel);
        let (xs, ys, ps) = (vec2(&d["train_x"]), vec1(&d["train_y"]), vec1(&d["prior_train"]));
        for ((x, y), p) in xs.iter().zip(&ys).zip(&ps) {
            gp.add(x, y - p).unwrap();
        }
        let beta = d["ucb_beta"].as_f64().unwrap();
        let (qx, qp) = (vec2(&d["query_x"]), vec1(&d["prior_query"]));
        let (mean, sn, sl, ucb) = (vec1(&d["mean"]), vec1(&d["std_with_noise"]), vec1(&d["std_latent"]), vec1(&d["ucb_with_noise_std"]));
        for i in 0..qx.len() {
            let p = gp.predict(&qx[i]);
            let m = qp[i] + p.mean;
            let (s_n, s_l) = (p.std(true), p.std(false));
            let u = m + beta.sqrt() * s_n;
            assert!(close(m, mean[i], 1e-7, 1e-12), "{name} query {i}: mean {m} vs {}", mean[i]);
            assert!(close(s_n, sn[i], 1e-7, 1e-12), "{name} query {i}: std_with_noise {s_n} vs {}", sn[i]);
            assert!(close(s_l, sl[i], 1e-7, 1e-12), "{name} query {i}: std_latent {s_l} vs {}", sl[i]);
            assert!(close(u, ucb[i], 1e-7, 1e-12), "{name} query {i}: ucb {u} vs {}", ucb[i]);
            checked += 1;
        }
        if let Some(lml) = d["log_marginal_likelihood"].as_f64() {
            let got = gp.log_marginal_likelihood();
            assert!(close(got, lml, 1e-6, 0.0), "{name}: log marginal likelihood {got} vs {lml}");
        }
    }
    eprintln!("gp_fixtures: {} files, {checked} query points", files.len());
}

/// The fitted kernel (`gp::hyper`, the fitted agents) against BoTorch 0.18.1's `SingleTaskGP`
/// (fixtures by `scripts/gp_fit_fixtures.py`, versions in each file): the objective at a fixed
/// point to 1e-8, the posterior under BoTorch's fitted hyperparameters to 1e-8, and our own fit
/// reaching BoTorch's optimum (loss within 1e-4, length scales and noise within 5 % in log).
#[test]
fn gp_fit_fixtures() {
    use articulate::gp::hyper::{self, FitData, MeanModel, Standardisation};
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gp-fit");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok().map(|e| e.path())).collect();
    files.retain(|p| p.extension().is_some_and(|x| x == "json"));
    files.sort();
    assert!(files.len() >= 6, "fixtures missing in {}", dir.display());
    // BoTorch's standardisation: no floor on the signal scale.
    let cfg = articulate::config::HyperFitConfig { min_signal_sd: 0.0, ..Default::default() };
    for file in &files {
        let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
        let name = file.file_name().unwrap().to_string_lossy().to_string();
        let x: Vec<f64> = vec2(&d["train_x"]).concat();
        let t = vec1(&d["train_y"]);
        let ranges: Vec<f64> = vec2(&d["bounds"]).iter().map(|b| b[1] - b[0]).collect();
        let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: articulate::gp::Seam::None, mean: MeanModel::Constant, prior: &[] };
        let st = Standardisation::of(&t, MeanModel::Constant, 0.07);
        assert!(close(st.offset, d["standardisation"]["offset"].as_f64().unwrap(), 1e-12, 1e-15), "{name}: offset");
        assert!(close(st.scale, d["standardisation"]["scale"].as_f64().unwrap(), 1e-12, 0.0), "{name}: scale");
        let y: Vec<f64> = t.iter().map(|v| (v - st.offset) / st.scale).collect();
        let u_of = |h: &serde_json::Value| -> Vec<f64> {
            let mut u: Vec<f64> = vec1(&h["length_scales_unit"]).iter().map(|l| l.ln()).collect();
            u.push(h["noise_standardised"].as_f64().unwrap().ln());
            u
        };
        // The objective (likelihood, priors, profiled constant) at a fixed point.
        let at = &d["at_theta"];
        let o = hyper::objective(&data, &y, &[], &u_of(at), &cfg, f64::NEG_INFINITY).unwrap();
        assert!(close(o.constant, at["constant_standardised"].as_f64().unwrap(), 1e-8, 1e-10), "{name}: constant {}", o.constant);
        assert!(close(o.loss, at["loss"].as_f64().unwrap(), 1e-8, 1e-10), "{name}: loss {} vs {}", o.loss, at["loss"]);
        // The posterior under BoTorch's fitted hyperparameters, in raw units.
        let f = &d["fitted"];
        let u = u_of(f);
        let dim = ranges.len();
        let s2 = st.scale * st.scale;
        let kernel = Kernel {
            signal_variance: s2,
            length_scales: (0..dim).map(|j| u[j].exp() * ranges[j]).collect(),
            noise_variance: s2 * u[dim].exp(),
            jitter: 0.0,
            seam: articulate::gp::Seam::None,
        };
        let mean = st.offset + st.scale * f["constant_standardised"].as_f64().unwrap();
        let mut gp = Gp::new(kernel);
        for (xi, ti) in x.chunks(dim).zip(&t) {
            gp.add(xi, ti - mean).unwrap();
        }
        let (qx, pm, pv) = (vec2(&d["query_x"]), vec1(&d["posterior_mean"]), vec1(&d["posterior_variance"]));
        for (i, q) in qx.iter().enumerate() {
            let p = gp.predict(q);
            assert!(close(mean + p.mean, pm[i], 1e-8, 1e-12), "{name} query {i}: mean {} vs {}", mean + p.mean, pm[i]);
            assert!(close(p.var_latent, pv[i], 1e-6, 1e-10 * s2), "{name} query {i}: variance {} vs {}", p.var_latent, pv[i]);
        }
        // Our fit from our starts reaches BoTorch's optimum.
        let reference = Kernel::for_policy(if dim == 2 { PolicyType::Prismatic } else { PolicyType::Revolute }, &Config::default().gp);
        let ours = hyper::fit(&data, &cfg, &reference, None, true).unwrap();
        let theirs = f["loss"].as_f64().unwrap();
        assert!(ours.loss < theirs + 1e-4, "{name}: our optimum {} vs BoTorch's {theirs}", ours.loss);
        if (ours.loss - theirs).abs() < 1e-4 {
            for (j, (a, b)) in ours.u.iter().zip(&u).enumerate() {
                assert!((a - b).abs() < 0.05, "{name}: ln hyperparameter {j}: ours {a} vs BoTorch's {b}");
            }
        }
        eprintln!("{name}: loss ours {:.6} BoTorch {theirs:.6}, u ours {:?} BoTorch {u:?}", ours.loss, ours.u);
    }
}

// ---------------------------------------------------------------------------------------------
// Physics against §6–§7

fn slider(range: f64, angle: f64) -> Mechanism {
    Mechanism { seed: 0, params: MechanismParams::Slider(SliderParams { x_offset: 0.0, z_offset: 0.0, range, angle }) }
}

#[test]
fn ground_truth_succeeds_on_100_sliders_and_100_doors() {
    let c = Config::default();
    for kind in [MechanismKind::Slider, MechanismKind::Door] {
        let mut worst: f64 = -1.0;
        for seed in 0..100 {
            let m = Mechanism::from_seed(kind, seed, &c);
            let r = sim::execute(&m, &Action::ground_truth(&m, &c), &c).unwrap();
            assert!(r.regret < 0.05, "{kind} seed {seed}: {r:?}");
            worst = worst.max(r.regret);
        }
        eprintln!("{kind}: worst ground-truth regret {worst:.4}");
    }
}

#[test]
fn slider_motion_against_pitch_error_reproduces_the_reference() {
    // §7.3: δ = 0.1 → 0.110 m, 0.3 → 0.038 m, π/2 → 0, on a long slider; ±30 %.
    let c = Config::default();
    let m = slider(0.5, 1.1);
    // The whole §7.3 table, printed for the record (asserted at δ = 0.1, 0.3 and π/2 below).
    for (delta, reference) in
        [(0.02, 0.25), (0.05, 0.21), (0.1, 0.110), (0.15, 0.070), (0.2, 0.059), (0.3, 0.038), (0.5, 0.026), (0.8, 0.012), (1.2, 0.006)]
    {
        // Pitch error on the side that stays inside the bounds for every δ of the table.
        let a = Action::new(PolicyType::Prismatic, vec![-1.1 - delta, 0.25], &c.actions).unwrap();
        let r = sim::execute(&m, &a, &c).unwrap();
        eprintln!("δ = {delta:.2}: motion {:.3} m (reference {reference:.3})", r.net_motion);
    }
    for (delta, want) in [(0.1, 0.110), (0.3, 0.038)] {
        for q in [0.25, -0.25] {
            let a = Action::new(PolicyType::Prismatic, vec![-1.1 + delta, q], &c.actions).unwrap();
            let r = sim::execute(&m, &a, &c).unwrap();
            assert!((r.net_motion - want).abs() < 0.3 * want, "δ {delta} q {q}: motion {} vs {want}", r.net_motion);
        }
    }
    let a = Action::new(PolicyType::Prismatic, vec![-1.1 - PI / 2.0, 0.25], &c.actions).unwrap();
    let r = sim::execute(&m, &a, &c).unwrap();
    assert!(r.net_motion < 0.005, "perpendicular push: {}", r.net_motion);
    // Symmetric in the sign of q, and overshooting q is harmless.
    let plus = sim::execute(&m, &Action::new(PolicyType::Prismatic, vec![-1.1, 0.25], &c.actions).unwrap(), &c).unwrap();
    let minus = sim::execute(&m, &Action::new(PolicyType::Prismatic, vec![-1.1, -0.25], &c.actions).unwrap(), &c).unwrap();
    assert!((plus.net_motion - minus.net_motion).abs() < 0.01 * plus.net_motion, "{plus:?} {minus:?}");
    let short = slider(0.2, 0.4);
    let over = sim::execute(&short, &Action::new(PolicyType::Prismatic, vec![-0.4, 0.25], &c.actions).unwrap(), &c).unwrap();
    assert!(over.regret < 0.05, "overshoot past the limit: {over:?}");
}

fn door() -> Mechanism {
    Mechanism {
        seed: 0,
        params: MechanismParams::Door(DoorParams {
            x_offset: 0.0,
            z_offset: 0.0,
            width: 0.12,
            height: 0.1,
            handle_offset_z: 0.0,
            flipped: false,
        }),
    }
}

#[test]
fn door_reward_landscape_matches_the_reference() {
    let c = Config::default();
    let m = door();
    let r_true = 0.10;
    let run = |pitch: f64, r: f64, q: f64| {
        sim::execute(&m, &Action::new(PolicyType::Revolute, vec![pitch, r, q], &c.actions).unwrap(), &c).unwrap()
    };
    // |q| ≥ 1.473 is needed for success.
    assert!(run(PI, r_true, -1.45).regret > 0.05);
    assert!(run(PI, r_true, -PI / 2.0).regret < 0.05);
    // Radius error ±0.02 ⇒ regret ≈ 0.27–0.35 (allow a margin around the band).
    for dr in [0.02, -0.02] {
        let e = run(PI, r_true + dr, -PI / 2.0).regret;
        assert!((0.2..0.42).contains(&e), "radius error {dr}: regret {e}");
    }
    // Pitch π off (the hinge on the wrong side) ⇒ regret ≈ 0.8.
    let e = run(0.0, r_true, -PI / 2.0).regret;
    assert!((0.7..0.9).contains(&e), "wrong hinge side: regret {e}");
}

#[test]
fn random_matched_actions_have_the_reference_statistics() {
    // §7.3: sliders 3.8 % success (2–6 %), doors ≈ 0, door motion/max median ≈ 0.2–0.3.
    let c = Config::default();
    for kind in [MechanismKind::Slider, MechanismKind::Door] {
        let mut rng = rng_for(2024, 0);
        let mut ratios = Vec::new();
        let mut successes = 0;
        for seed in 1000..1030 {
            let m = Mechanism::from_seed(kind, seed, &c);
            for _ in 0..40 {
                let a = Action::random(PolicyType::matched(kind), &mut rng, &c.actions);
                let r = sim::execute(&m, &a, &c).unwrap();
                successes += (r.regret < 0.05) as usize;
                ratios.push(r.net_motion / m.max_net_motion(&c));
            }
        }
        ratios.sort_by(f64::total_cmp);
        let rate = successes as f64 / 1200.0;
        let median = ratios[600];
        eprintln!("{kind}: random success {rate:.3}, motion/max median {median:.3}");
        match kind {
            MechanismKind::Slider => assert!((0.02..=0.06).contains(&rate), "slider random success rate {rate}"),
            MechanismKind::Door => {
                assert!(rate <= 0.005, "door random success rate {rate}");
                assert!((0.15..=0.35).contains(&median), "door motion/max median {median}");
            }
        }
    }
}

#[test]
fn determinism_and_joint_limits() {
    let c = Config::default();
    let mut rng = rng_for(5, 0);
    for kind in [MechanismKind::Slider, MechanismKind::Door] {
        for seed in 0..20 {
            let m = Mechanism::from_seed(kind, seed, &c);
            let a = Action::random(PolicyType::matched(kind), &mut rng, &c.actions);
            let r1 = sim::execute(&m, &a, &c).unwrap();
            let r2 = sim::execute(&m, &a, &c).unwrap();
            assert_eq!(r1.net_motion.to_bits(), r2.net_motion.to_bits());
            // Joint limits hold throughout (rapier's limits are stiff constraints: 1 mm / 0.01 rad slack).
            let (lo, hi, tol) = match &m.params {
                MechanismParams::Slider(s) => (-s.range / 2.0, s.range / 2.0, 1e-3),
                MechanismParams::Door(d) => {
                    let l = d.limits(&c);
                    (l[0], l[1], 1e-2)
                }
            };
            let mut it = Interaction::new(&m, &a, &c).unwrap();
            while it.step().unwrap() {
                let q = it.world().joint_position();
                assert!(q >= lo - tol && q <= hi + tol, "{kind} seed {seed}: joint {q} outside [{lo}, {hi}]");
            }
        }
    }
    let _ = MechanismWorld::new(&slider(0.3, 0.0), &c);
}

// ---------------------------------------------------------------------------------------------
// Context images against the §3.1 pinhole model

mod render {
    use super::*;
    use articulate::mechanism::geometry;
    use articulate::render::scene::Role;
    use articulate::render::{ContextRenderer, RgbImage};
    use bevy::math::DVec3;

    fn project(c: &Config, p: DVec3) -> (f64, f64) {
        c.camera.project(p.to_array())
    }

    /// Continuous model coordinates of pixel (c, r) of our frame.
    fn model_uv(c: &Config, col: u32, row: u32) -> (f64, f64) {
        let o = c.camera.sample_offset_px;
        (col as f64 + 0.5 + o[0], row as f64 + 0.5 + o[1])
    }

    fn pixels_of(img: &RgbImage, rgb: [u8; 3]) -> Vec<(u32, u32)> {
        let mut out = vec![];
        for r in 0..img.height {
            for col in 0..img.width {
                if img.pixel(col, r) == rgb {
                    out.push((col, r));
                }
            }
        }
        out
    }

    /// The privileged keypoint targets (`render::look::supervised_pixels`) on real context
    /// crops: the handle's target pixel shows the handle, and just inside each end of a slider's
    /// axis the crop shows the track (or the handle), for 12 sliders and 12 doors.
    #[test]
    fn supervised_keypoint_pixels_land_on_the_rendered_mechanism() {
        let c = Config::default();
        let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
        let shows = |img: &RgbImage, [col, row]: [f64; 2], roles: &[Role]| {
            let (col, row) = (col.round() as i64, row.round() as i64);
            (-1..=1).any(|dc| {
                (-1..=1).any(|dr| {
                    let (x, y) = (col + dc, row + dr);
                    x >= 0 && y >= 0 && x < img.width as i64 && y < img.height as i64 && {
                        let px = img.pixel(x as u32, y as u32);
                        roles.iter().any(|r| r.flat_rgb(&c) == px)
                    }
                })
            })
        };
        for seed in 0..12u64 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, seed, &c);
                let img = renderer.render_context(&m).unwrap();
                let [handle, a, b] = articulate::render::look::supervised_pixels(&m, &c);
                let inside = |p: [f64; 2]| p[0] >= 0.0 && p[1] >= 0.0 && p[0] < img.width as f64 && p[1] < img.height as f64;
                let handle_role = if kind == MechanismKind::Slider { Role::SliderHandle } else { Role::DoorHandle };
                assert!(!inside(handle) || shows(&img, handle, &[handle_role]), "{kind:?} {seed}: no handle at {handle:?}");
                if kind == MechanismKind::Slider {
                    for (end, other) in [(a, b), (b, a)] {
                        let near = [end[0] + (other[0] - end[0]) * 0.08, end[1] + (other[1] - end[1]) * 0.08];
                        let ok = !inside(near) || shows(&img, near, &[Role::Track, Role::SliderHandle]);
                        assert!(ok, "{kind:?} {seed}: no track just inside its end {end:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn context_images_match_the_pinhole_model() {
        let c = Config::default();
        let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
        let red = Role::SliderHandle.flat_rgb(&c);
        let grey = Role::Track.flat_rgb(&c);
        let board = Role::Board.flat_rgb(&c);
        let dark = Role::DoorHandle.flat_rgb(&c);
        for seed in 0..12u64 {
            // Sliders: handle centroid and track line.
            let m = Mechanism::from_seed(MechanismKind::Slider, seed, &c);
            let MechanismParams::Slider(s) = m.params else { unreachable!() };
            let full = renderer.render_full(&m).unwrap();
            let reds = pixels_of(&full, red);
            assert!(!reds.is_empty(), "slider {seed}: no red pixels");
            let (mut cu, mut cv) = (0.0, 0.0);
            for &(col, row) in &reds {
                let (u, v) = model_uv(&c, col, row);
                cu += u;
                cv += v;
            }
            let n = reds.len() as f64;
            let (pu, pv) = project(&c, geometry::slider_handle_centre(&c, &s));
            let err = ((cu / n - pu).powi(2) + (cv / n - pv).powi(2)).sqrt();
            assert!(err < 1.5, "slider {seed}: red centroid {:.2},{:.2} vs projected {pu:.2},{pv:.2}", cu / n, cv / n);
            let centre = geometry::world_from_board(&c, s.x_offset, c.busybox.thickness / 2.0, s.z_offset);
            let u_axis = s.world_axis(&c);
            let (a, b) = (project(&c, centre - u_axis * s.range / 2.0), project(&c, centre + u_axis * s.range / 2.0));
            let greys = pixels_of(&full, grey);
            assert!(greys.len() > 10, "slider {seed}: track barely visible");
            for &(col, row) in &greys {
                let (u, v) = model_uv(&c, col, row);
                // Distance from the projected track segment.
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let t = (((u - a.0) * dx + (v - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                let dist = ((u - a.0 - t * dx).powi(2) + (v - a.1 - t * dy).powi(2)).sqrt();
                assert!(dist < 3.0, "slider {seed}: grey pixel ({col},{row}) {dist:.2} px off the track line");
            }
            // Doors: the red rectangle's extent.
            let m = Mechanism::from_seed(MechanismKind::Door, seed, &c);
            let MechanismParams::Door(d) = m.params else { unreachable!() };
            let full = renderer.render_full(&m).unwrap();
            // The plate's own (red) pixels: the dark handle sticks out towards the camera and
            // can overhang the plate's outline in perspective.
            let door_px = pixels_of(&full, red);
            let (umin, umax) = door_px.iter().map(|p| model_uv(&c, p.0, p.1).0).fold((f64::MAX, f64::MIN), |m, u| (m.0.min(u), m.1.max(u)));
            let (vmin, vmax) = door_px.iter().map(|p| model_uv(&c, p.0, p.1).1).fold((f64::MAX, f64::MIN), |m, v| (m.0.min(v), m.1.max(v)));
            let bb = d.bounding_box();
            let y = geometry::board_face_y(&c) + c.door.plate_thickness;
            let p0 =
                project(&c, geometry::world_from_board(&c, bb.x[0], 0.0, bb.z[0]) + DVec3::new(0.0, y - c.busybox.board_centre[1], 0.0));
            let p1 =
                project(&c, geometry::world_from_board(&c, bb.x[1], 0.0, bb.z[1]) + DVec3::new(0.0, y - c.busybox.board_centre[1], 0.0));
            let (eu0, eu1) = (p0.0.min(p1.0), p0.0.max(p1.0));
            let (ev0, ev1) = (p0.1.min(p1.1), p0.1.max(p1.1));
            for (got, want, what) in [(umin, eu0, "left"), (umax, eu1, "right"), (vmin, ev0, "top"), (vmax, ev1, "bottom")] {
                assert!((got - want).abs() < 2.0, "door {seed}: {what} edge {got:.2} vs {want:.2}");
            }
            // Only the palette (plus floor and sky outside the board) appears: no antialiasing.
            let crop = renderer.render_context(&m).unwrap();
            for r in 0..crop.height {
                for col in 0..crop.width {
                    let p = crop.pixel(col, r);
                    assert!([red, dark, board, grey].contains(&p), "door {seed}: off-palette pixel {p:?} at ({col},{r})");
                }
            }
        }
        // The same mechanism always gives the same pixels, alone or inside a pipelined batch.
        let m = Mechanism::from_seed(MechanismKind::Slider, 5, &c);
        assert_eq!(renderer.render_context(&m).unwrap(), renderer.render_context(&m).unwrap());
        let batch: Vec<Mechanism> =
            (0..40u64).map(|s| Mechanism::from_seed(if s % 2 == 0 { MechanismKind::Slider } else { MechanismKind::Door }, s, &c)).collect();
        let together = renderer.render_context_batch(&batch).unwrap();
        for (i, m) in batch.iter().enumerate().step_by(7) {
            assert_eq!(together[i], renderer.render_context(m).unwrap(), "batch image {i} differs from its single render");
        }
    }
    /// The realistic style (#28) goes through the same camera model, is a function of the seed
    /// (alone or in a batch), and randomisation really changes what colour says.
    #[test]
    fn realistic_images_follow_the_camera_model_and_the_seed() {
        use articulate::config::{Randomise, RenderStyle};
        let mut c = Config::default();
        c.render.style = RenderStyle::Realistic;
        let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
        let reddish = |p: [u8; 3]| p[0] > 120 && (p[1] as u32 + p[2] as u32) < p[0] as u32;
        for seed in 0..4u64 {
            let m = Mechanism::from_seed(MechanismKind::Slider, seed, &c);
            let MechanismParams::Slider(s) = m.params else { unreachable!() };
            let full = renderer.render_full(&m).unwrap();
            let reds: Vec<(u32, u32)> = (0..full.height)
                .flat_map(|r| (0..full.width).map(move |col| (col, r)))
                .filter(|&(col, r)| reddish(full.pixel(col, r)))
                .collect();
            assert!(reds.len() > 5, "slider {seed}: the red handle is lit and visible");
            let n = reds.len() as f64;
            let (cu, cv) = reds.iter().fold((0.0, 0.0), |a, &(col, r)| {
                let (u, v) = model_uv(&c, col, r);
                (a.0 + u / n, a.1 + v / n)
            });
            let (pu, pv) = project(&c, geometry::slider_handle_centre(&c, &s));
            assert!(
                ((cu - pu).powi(2) + (cv - pv).powi(2)).sqrt() < 2.0,
                "slider {seed}: handle at {cu:.1},{cv:.1}, model {pu:.1},{pv:.1}"
            );
            // Shaded and antialiased: far more colours than the flat palette's handful.
            let colours: std::collections::HashSet<[u8; 3]> = full.data.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
            assert!(colours.len() > 200, "slider {seed}: only {} colours", colours.len());
        }
        c.render.randomise = Some(Randomise::default());
        let mut renderer = ContextRenderer::new(&c).unwrap();
        let batch: Vec<Mechanism> =
            (0..20u64).map(|s| Mechanism::from_seed(if s % 2 == 0 { MechanismKind::Slider } else { MechanismKind::Door }, s, &c)).collect();
        let together = renderer.render_context_batch(&batch).unwrap();
        for (i, m) in batch.iter().enumerate().step_by(3) {
            assert_eq!(together[i], renderer.render_context(m).unwrap(), "randomised image {i} differs from its single render");
        }
        // The board's centre pixel changes colour from mechanism to mechanism.
        let centres: std::collections::HashSet<[u8; 3]> = together.iter().map(|img| img.pixel(58, 20)).collect();
        assert!(centres.len() > 10, "randomised boards: {} distinct colours in 20", centres.len());
        // `training.looks`' further draws: draw 0 is the image itself, draw 2 is what a renderer
        // made with draw 2's settings draws, and another draw is another look.
        let few = &batch[..3];
        assert_eq!(renderer.render_context_draw(few, 0).unwrap(), together[..3].to_vec());
        let second = renderer.render_context_draw(few, 2).unwrap();
        let salted = Config { render: c.render.draw(2), ..c.clone() };
        assert_eq!(second, ContextRenderer::new(&salted).unwrap().render_context_batch(few).unwrap());
        assert!(second.iter().zip(&together).all(|(a, b)| a != b), "draw 2 shows another look");
        assert_eq!(renderer.render_context_batch(few).unwrap(), together[..3].to_vec(), "the renderer's own look is back");
    }

    /// `training.augment = "symmetry"` is exact: an augmented image is (up to resampling at
    /// edges) the render of the transformed mechanism, and the transformed action moves the
    /// transformed mechanism as far as the original action moved the original, along the
    /// transformed displacement.
    #[test]
    fn symmetry_augmentation_matches_a_real_render_and_a_real_rollout() {
        use articulate::prior::augment::BoardSymmetry;
        use rand::SeedableRng;
        let c = Config::default();
        let mut renderer = ContextRenderer::new(&c).expect("a GPU adapter (mesa-vulkan-drivers)");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let differing = |a: &RgbImage, b: &RgbImage| a.data.chunks(3).zip(b.data.chunks(3)).filter(|(x, y)| x != y).count();
        for seed in 0..8u64 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, 100 + seed, &c);
                let g = BoardSymmetry::draw(&mut rng, &m, &c);
                let moved = g.apply_mechanism(&m, &c);
                let (img, truth) = (renderer.render_context(&m).unwrap(), renderer.render_context(&moved).unwrap());
                let augmented = g.apply_image(&img, &c);
                // The mechanism's own pixels: what an error in the transformation would move.
                let board = Role::Board.flat_rgb(&c);
                let own = truth.data.chunks(3).filter(|p| *p != board).count();
                let (bad, control) = (differing(&augmented, &truth), differing(&img, &truth));
                eprintln!("{kind} {seed} {g:?}: {bad} pixels differ from the render ({own} mechanism pixels; untransformed {control})");
                assert!(bad * 5 <= own, "{kind} {seed} {g:?}: {bad} of {own} pixels differ");
                if g != BoardSymmetry::IDENTITY {
                    assert!(control > 2 * bad, "{kind} {seed}: the untransformed image is as close ({control} vs {bad})");
                }
                // Physics: the ground truth and two random actions, moved along.
                let policy = PolicyType::matched(kind);
                let mut actions = vec![Action::ground_truth(&m, &c)];
                actions.extend((0..2).map(|_| Action::random(policy, &mut rng, &c.actions)));
                for a in actions {
                    let mut params = a.params.clone();
                    g.apply_action(policy, &mut params);
                    let b = Action::new(policy, params, &c.actions).unwrap();
                    let (r0, r1) = (sim::execute(&m, &a, &c).unwrap(), sim::execute(&moved, &b, &c).unwrap());
                    assert!(
                        (r0.net_motion - r1.net_motion).abs() < 2e-3 + 0.02 * r0.net_motion,
                        "{kind} {seed} {g:?}: {a:?} moved {} but {b:?} moved the transformed mechanism {}",
                        r0.net_motion,
                        r1.net_motion
                    );
                    // The displacement loss's target transforms with the board (`apply_vector`).
                    let (want, got) = (g.apply_vector(r0.displacement), r1.displacement);
                    let err = (0..3).map(|i| (want[i] - got[i]).powi(2)).sum::<f64>().sqrt();
                    assert!(err < 2e-3 + 0.02 * r0.net_motion, "{kind} {seed} {g:?}: displacement {got:?}, expected {want:?}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The explorer, headless

#[test]
fn headless_explorer_writes_screenshots_of_the_whole_ui() {
    let dir = std::env::temp_dir().join(format!("articulate-explorer-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
        .args(["explore", "--headless", "--steps", "2", "--domain", "slider", "--seed", "4", "--agent", "gp-ucb", "--screenshots"])
        .arg(&dir)
        .arg("--gif")
        .arg(dir.join("session.gif"))
        .output()
        .expect("run the explorer");
    assert!(out.status.success(), "explorer failed: {}", String::from_utf8_lossy(&out.stderr));
    let mut shots: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    shots.sort();
    assert_eq!(shots.len(), 2, "{shots:?}");
    assert!(dir.join("session.json").is_file(), "the session is written beside the screenshots");
    let gif = std::fs::File::open(dir.join("session.gif")).expect("the recording");
    let mut decoder = gif::DecodeOptions::new().read_info(gif).expect("a GIF");
    let mut frames = 0;
    while decoder.read_next_frame().expect("a frame").is_some() {
        frames += 1;
    }
    assert!(frames >= 3, "the recording of two steps has {frames} frames");
    let img = image::open(shots.last().unwrap()).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1280, 720));
    let distinct = |x0: u32, y0: u32, x1: u32, y1: u32| {
        let mut set = std::collections::HashSet::new();
        for y in y0..y1 {
            for x in x0..x1 {
                set.insert(img.get_pixel(x, y).0);
            }
        }
        set.len()
    };
    assert!(distinct(0, 0, 1280, 720) > 200, "the UI looks blank");
    // The four heatmap tiles (right panel): none is uniform.
    for (x0, y0) in [(865, 40), (1065, 40), (865, 240), (1065, 240)] {
        let n = distinct(x0 + 20, y0 + 20, x0 + 180, y0 + 160);
        assert!(n > 3, "heatmap tile at ({x0},{y0}) is uniform ({n} colours)");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The realistic 3D view (`--realistic`) is drawn with its own cheap lit material
/// (`shaders/lit.wgsl`, bevy's shadow and light bindings): a shader that failed to build would
/// leave the view the clear colour. Textured, lit and shadowed, it shows many colours.
#[test]
fn headless_explorer_draws_the_realistic_view() {
    let dir = std::env::temp_dir().join(format!("articulate-explorer-realistic-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
        .args([
            "explore",
            "--headless",
            "--realistic",
            "--steps",
            "1",
            "--domain",
            "door",
            "--seed",
            "4",
            "--agent",
            "gp-ucb",
            "--screenshots",
        ])
        .arg(&dir)
        .output()
        .expect("run the explorer");
    assert!(out.status.success(), "explorer failed: {}", String::from_utf8_lossy(&out.stderr));
    let shot =
        std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok().map(|e| e.path())).find(|p| p.extension().is_some_and(|e| e == "png"));
    let img = image::open(shot.expect("a screenshot")).unwrap().to_rgb8();
    let mut colours = std::collections::HashSet::new();
    for y in 100..700 {
        for x in 320..840 {
            colours.insert(img.get_pixel(x, y).0);
        }
    }
    assert!(colours.len() > 1000, "the realistic 3D view shows {} colours", colours.len());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The explorer drives the same episode as `evaluate`: its session.json outcome is evaluate's
/// per-mechanism entry, for agents with and without the shipped priors.
#[test]
fn headless_explorer_session_equals_evaluate() {
    let bin = env!("CARGO_BIN_EXE_articulate");
    for (domain, agent, seed) in [("slider", "gp-ucb", "4"), ("door", "cpp", "1000003"), ("slider", "nn-only", "1000001")] {
        let dir = std::env::temp_dir().join(format!("articulate-session-{}-{agent}", std::process::id()));
        let run = |args: &[&str]| {
            let out = std::process::Command::new(bin).args(args).output().expect("run articulate");
            assert!(out.status.success(), "{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
        };
        let shots = dir.display().to_string();
        let common = ["--domain", domain, "--agent", agent];
        run(&[&["explore", "--headless", "--steps", "100", "--every", "0", "--seed", seed, "--screenshots", &shots][..], &common].concat());
        let eval = dir.join("evaluate.json").display().to_string();
        run(&[&["evaluate", "--seed-start", seed, "--count", "1", "--json", &eval][..], &common].concat());
        let read = |f: &str| serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap();
        let (session, evaluated) = (read("session.json"), read("evaluate.json"));
        assert_eq!(session["outcome"], evaluated["per_mechanism"][0], "{domain} {agent} {seed}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Evaluation is the same bytes whatever CPU kernels libtorch and oneDNN would pick on another
/// host (issue #33): the inference encoder is plain Rust (`prior::encoder`). The same sessions
/// under three dispatch levels, one single-threaded.
#[test]
fn evaluation_is_the_same_bytes_under_every_cpu_dispatch_level() {
    let run = |env: &[(&str, &str)]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"));
        let prior = "assets/priors/faithful-L100/door.safetensors";
        c.args(["evaluate", "--domain", "door", "--agent", "cpp", "--prior", prior, "--seed-start", "1000000", "--count", "3"]);
        c.envs(env.iter().copied());
        let o = c.output().unwrap();
        assert!(o.status.success(), "{env:?}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["per_mechanism"].as_array().map(Vec::len), Some(3));
        v["per_mechanism"].to_string()
    };
    // Each outcome's count and final action to the last bit (a flipped argmax anywhere in a
    // session of 30–70 steps changes both).
    let auto = run(&[]);
    assert_eq!(auto, run(&[("ATEN_CPU_CAPABILITY", "default"), ("ONEDNN_MAX_CPU_ISA", "SSE41")]), "libtorch's baseline kernels");
    let avx2 = [("ATEN_CPU_CAPABILITY", "avx2"), ("ONEDNN_MAX_CPU_ISA", "AVX2"), ("RAYON_NUM_THREADS", "1"), ("OMP_NUM_THREADS", "1")];
    assert_eq!(auto, run(&avx2), "AVX2 kernels on one thread");
}

#[test]
fn bad_input_gives_clear_errors() {
    let run = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_articulate")).args(args).output().unwrap();
    let o = run(&["act", "--domain", "slider", "--seed", "1", "--action", "0.5,0.1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("outside its bounds"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["act", "--domain", "drawer", "--seed", "1", "--ground-truth"]);
    assert!(!o.status.success());
    let o = run(&["act", "--domain", "door", "--seed", "1", "--action", "1,x,2"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not a number"));
    let o = run(&["evaluate", "--domain", "slider", "--agent", "cpp", "--prior", "/nonexistent.safetensors", "--count", "1"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("/nonexistent.safetensors"));
    let o = run(&["evaluate", "--domain", "slider", "--agent", "gp-ucb", "--count", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--count 0"), "{err}");
    // An unknown agent lists every kind, the fitted ones and πBO included.
    let o = run(&["evaluate", "--domain", "slider", "--agent", "gp-ucb-tuned", "--count", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && ["gp-ucb-fitted", "cpp-fitted", "pibo", "pibo-fixed"].iter().all(|k| err.contains(k)), "{err}");
    // A continual file whose first agent needs a prior it cannot have yet.
    let tmp_cont = std::env::temp_dir().join(format!("articulate-continual-first-{}.toml", std::process::id()));
    let ci = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci-continual.toml")).unwrap();
    std::fs::write(&tmp_cont, ci.replacen("random_per_mechanism", "first_agent = \"cpp-fitted\"\nrandom_per_mechanism", 1)).unwrap();
    let o = run(&["continual", "--config", tmp_cont.to_str().unwrap()]);
    let _ = std::fs::remove_file(&tmp_cont);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("first_agent"), "{err}");
    // diagnose takes an ensemble file: judged by its mean, the keypoints its first member's (said so).
    let tmp = std::env::temp_dir().join(format!("articulate-diag-ensemble-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let ens = tmp.join("door-ensemble.safetensors");
    let (a, b) = ("assets/priors/faithful-L100/door.safetensors", "assets/priors/door.safetensors");
    let o = run(&["ensemble", "--prior", a, "--prior", b, "--out", ens.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let diag = tmp.join("diag.json");
    let o = run(&[
        "diagnose",
        "--domain",
        "door",
        "--prior",
        ens.to_str().unwrap(),
        "--count",
        "1",
        "--probe-count",
        "4",
        "--json",
        diag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("software rendering"), "the adapter warning is not shown by default");
    let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&diag).unwrap()).unwrap();
    std::fs::remove_dir_all(&tmp).unwrap();
    assert_eq!(d["config"]["keypoints_of"], "member 1 of 2");
    assert!(d["config"]["prior_summary"].as_str().unwrap().starts_with("ensemble of 2"), "{}", d["config"]);
    assert_eq!(d["per_mechanism"][0]["keypoints"].as_array().map(|k| k.len()), Some(16));
    // No GPU adapter, no display: clear errors naming the fix, not panics.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
        .args(["render", "--domain", "slider", "--seed", "1", "--out", "/tmp/never-written.png"])
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent-icd.json")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("mesa-vulkan-drivers") && !err.contains("panicked"), "{err}");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
        .arg("explore")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--headless") && !err.contains("panicked"), "{err}");
    let o = run(&["act", "--domain", "slider", "--seed", "3", "--ground-truth", "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["mechanism"]["kind"], "slider");
    for key in ["x_offset", "z_offset", "range", "angle"] {
        assert!(v["mechanism"]["params"][key].is_number(), "missing {key}");
    }
    assert!(v["results"][0]["regret"].as_f64().unwrap() < 0.05);
}

// ---------------------------------------------------------------------------------------------
// The protocol end to end (tiny), resumed after an interruption

/// `articulate experiment --config CONFIG --out OUT`, to run or spawn (more flags appended).
fn experiment_command(config: &std::path::Path, out: &std::path::Path) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"));
    c.arg("experiment").arg("--config").arg(config).arg("--out").arg(out);
    c
}

#[test]
fn tiny_experiment_runs_and_resumes_to_the_same_results() {
    let dir = std::env::temp_dir().join(format!("articulate-experiment-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci.toml");
    let run = || {
        let o = experiment_command(&config, &dir).output().unwrap();
        assert!(o.status.success(), "experiment failed: {}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(dir.join("results.csv")).unwrap()
    };
    let first = run();
    assert!(first.lines().count() > 1, "{first}");
    for plot in ["regret-slider.png", "nn-vs-cpp-slider.png", "hists-slider.png"] {
        assert!(dir.join("plots").join(plot).exists(), "missing {plot}");
    }
    // Simulate a kill: drop a trained model and an evaluation, then resume.
    let units: Vec<_> = std::fs::read_dir(dir.join("units")).unwrap().filter_map(|e| e.ok().map(|e| e.path())).collect();
    let cpp = units.iter().find(|p| p.to_string_lossy().ends_with("-cpp.json")).expect("a cpp unit").clone();
    std::fs::remove_file(&cpp).unwrap();
    for e in std::fs::read_dir(dir.join("models")).unwrap().flatten() {
        std::fs::remove_file(e.path()).unwrap();
    }
    let resumed = run();
    assert_eq!(first, resumed, "the resumed run differs from the uninterrupted one");
    // The same protocol as three concurrent shard processes into one folder, then a merge.
    let sharded = dir.with_extension("sharded");
    let _ = std::fs::remove_dir_all(&sharded);
    let experiment = |extra: &[&str]| {
        let mut c = experiment_command(&config, &sharded);
        c.args(extra);
        c
    };
    let shards: Vec<_> = (0..3).map(|i| experiment(&["--shard", &format!("{i}/3")]).spawn().expect("start a shard")).collect();
    for mut child in shards {
        assert!(child.wait().unwrap().success(), "a shard failed");
    }
    assert!(!sharded.join("results.csv").exists(), "shards leave the results to the merge");
    let merged = experiment(&["--merge"]).output().unwrap();
    assert!(merged.status.success(), "merge failed: {}", String::from_utf8_lossy(&merged.stderr));
    assert_eq!(std::fs::read_to_string(sharded.join("results.csv")).unwrap(), first, "sharded + merged differs from one process");
    std::fs::remove_file(sharded.join("units").join("slider-baseline-random.json")).unwrap();
    let incomplete = experiment(&["--merge"]).output().unwrap();
    assert!(
        !incomplete.status.success() && String::from_utf8_lossy(&incomplete.stderr).contains("missing"),
        "a merge with a missing unit must fail"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&sharded);
}

/// A finished run resumed with a larger L (its `ls` grown) collects the mechanisms it lacks: the
/// new L trains on that many mechanisms, and the results equal a fresh run's of the grown file,
/// its data (images and further looks: the old mechanisms' are kept, the new ones' drawn) byte
/// for byte; a run with another M or config is refused. Randomised images with two looks.
#[test]
fn a_run_resumed_with_a_larger_l_collects_the_mechanisms_it_lacks() {
    let dir = std::env::temp_dir().join(format!("articulate-grown-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ci = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci.toml")).unwrap();
    assert!(ci.contains("ls = [3]") && ci.contains("epochs = 2\n"), "the test grows ci.toml's ls = [3]");
    let ci = ci.replace("epochs = 2\n", "epochs = 2\nlooks = 2\n") + "\n[config.render]\nstyle = \"realistic\"\nrandomise = {}\n";
    let (small, grown) = (dir.join("small.toml"), dir.join("grown.toml"));
    std::fs::write(&small, ci.replace("ls = [3]", "ls = [2]")).unwrap();
    std::fs::write(&grown, ci.replace("ls = [3]", "ls = [2, 4]")).unwrap();
    let run = |file: &std::path::Path, out: &std::path::Path| {
        let o = experiment_command(file, out).output().unwrap();
        assert!(o.status.success(), "experiment failed: {}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out.join("results.csv")).unwrap()
    };
    let (resumed, fresh) = (dir.join("resumed"), dir.join("fresh"));
    run(&small, &resumed);
    let grown_in_place = run(&grown, &resumed);
    let dataset: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(resumed.join("data/slider-gp-ucb-model0/dataset.json")).unwrap()).unwrap();
    assert_eq!(dataset["mechanisms"].as_array().map(Vec::len), Some(4), "L = 4 needs 4 mechanisms");
    assert_eq!(grown_in_place, run(&grown, &fresh), "the grown run differs from a fresh one");
    let arrays = |run: &std::path::Path| std::fs::read(run.join("data/slider-gp-ucb-model0/arrays.safetensors")).unwrap();
    assert!(arrays(&resumed) == arrays(&fresh), "the grown data's images or looks differ from a fresh run's");
    // Another M, or another setting of the config, in the same folder is refused (its units
    // and data are the first run's), and the folder is left as it was.
    let other = dir.join("other.toml");
    std::fs::write(&other, ci.replace("ls = [3]", "ls = [2, 4, 5]").replace("m = 10", "m = 8")).unwrap();
    let o = experiment_command(&other, &resumed).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("experiment.m = 10, not 8"), "{err}");
    std::fs::write(&other, format!("{}\n[config.gp]\nsignal_variance = 0.01\n", ci.replace("ls = [3]", "ls = [2, 4]"))).unwrap();
    let o = experiment_command(&other, &resumed).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("experiment.config.gp.signal_variance = 0.005, not 0.01"), "{err}");
    assert_eq!(grown_in_place, std::fs::read_to_string(resumed.join("results.csv")).unwrap(), "the refused runs changed nothing");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `[agent.KIND]` (an agent at its own validated setting): the fitted GP's β reaches its
/// sessions — its unit equals `evaluate` under that β and differs from the default's — and
/// the other baseline keeps the experiment's config.
#[test]
fn an_agents_own_keys_reach_its_sessions_alone() {
    use articulate::agent::AgentKind;
    use articulate::experiment::{EvaluateSpec, evaluate};
    let dir = std::env::temp_dir().join(format!("articulate-agent-keys-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ci = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci.toml")).unwrap();
    let file = dir.join("agent-keys.toml");
    let extra = "models = 1\nagents = []\nbaselines = [\"gp-ucb\", \"gp-ucb-fitted\"]\n";
    std::fs::write(&file, format!("{}\n[agent.gp-ucb-fitted.gp]\nbeta = 8.0\n", ci.replace("models = 1\n", extra))).unwrap();
    let out = dir.join("run");
    let o = experiment_command(&file, &out).output().unwrap();
    assert!(o.status.success(), "experiment failed: {}", String::from_utf8_lossy(&o.stderr));
    let unit = |agent: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(out.join("units").join(format!("slider-baseline-{agent}.json"))).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()["outcomes"].clone()
    };
    let mut config = Config::default();
    config.training.epochs = 2;
    config.protocol.cpp_t_steps = 2;
    let direct = |agent: AgentKind, beta: f64| {
        let mut c = config.clone();
        c.gp.beta = beta;
        let spec = EvaluateSpec { domain: MechanismKind::Slider, agent, seed_start: 1_000_000, count: 3, t: None, prior: None };
        serde_json::to_value(evaluate(&spec, &c, None, &|_| {}).unwrap()).unwrap()
    };
    assert_eq!(unit("gp-ucb-fitted"), direct(AgentKind::GpUcbFitted, 8.0));
    assert_ne!(unit("gp-ucb-fitted"), direct(AgentKind::GpUcbFitted, 2.0), "β = 8 explores otherwise");
    assert_eq!(unit("gp-ucb"), direct(AgentKind::GpUcb, 2.0), "an agent without a table runs the experiment's config");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A warm-start chain with a per-domain recipe (paper-plus.toml's machinery, tiny): each L's
/// checkpoint records the previous L's as its start (the smallest none), the door models train
/// on both passes of their data with their own training keys, the slider models without them.
#[test]
fn warm_start_chain_and_domain_recipes_reach_the_checkpoints() {
    let dir = std::env::temp_dir().join(format!("articulate-chain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci-chain.toml");
    let o = experiment_command(&config, &dir).output().unwrap();
    assert!(o.status.success(), "experiment failed: {}", String::from_utf8_lossy(&o.stderr));
    let c = articulate::config::Config::default();
    let info = |tag: &str, l: usize| {
        let path = dir.join("models").join(format!("{tag}-L{l}.safetensors"));
        let (net, info) = articulate::prior::load_checkpoint(&path, None, &c, tch::Device::Cpu).unwrap();
        assert_eq!(net.image_pool, 2, "{tag} L{l}");
        info.provenance
    };
    for (tag, weight, per_mechanism) in [("slider-gp-ucb-model0", 0.0, 6), ("door-gp-ucb-random-model0", 0.1, 12)] {
        let (first, second) = (info(tag, 2), info(tag, 3));
        assert_eq!(first.initialised_from, None, "{tag}: the smallest L starts from scratch");
        let from = second.initialised_from.expect("L = 3 starts from L = 2");
        assert!(from.ends_with(&format!("{tag}-L2.safetensors")), "{from}");
        assert_eq!(second.training.expect("recorded").optimum_weight, weight, "{tag}");
        assert_eq!(second.interactions, Some(3 * per_mechanism), "{tag}");
    }
    // The pre-trained GP: a blind chain of its own (same data and recipe), and at each L the
    // blind checkpoint with a kernel fitted across its L mechanisms.
    for tag in ["slider-gp-ucb-model0", "door-gp-ucb-random-model0"] {
        let blind = |l: usize| dir.join("models").join(format!("{tag}-blind-L{l}.safetensors"));
        let (net, info) = articulate::prior::load_checkpoint(&blind(3), None, &c, tch::Device::Cpu).unwrap();
        assert!(net.blind && net.pretrained_kernel.is_none(), "{tag}: the chain's link is the plain no-image network");
        assert!(info.provenance.initialised_from.expect("a warm start").ends_with(&format!("{tag}-blind-L2.safetensors")));
        let pretrained = dir.join("models").join(format!("{tag}-pretrained-gp-L3.safetensors"));
        let (net, _) = articulate::prior::load_checkpoint(&pretrained, None, &c, tch::Device::Cpu).unwrap();
        let k = net.pretrained_kernel.expect("the fitted kernel");
        let dim = if tag.starts_with("slider") { 2 } else { 3 };
        assert!(k.length_scales.len() == dim && k.signal_variance > 0.0 && k.noise_variance > 0.0, "{tag}: {k:?}");
    }
    let results = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert!(results.contains("door") && results.contains("gp-ucb-random"), "{results}");
    let rows = results.lines().filter(|l| l.contains(",pretrained-gp,")).count();
    assert_eq!(rows, 8, "two domains x two L x two mechanisms: {results}");
    // Jobs side by side (`model_workers`) give the bytes of one-thread trainings one at a time:
    // the workers' training threads are forced to 1, and which worker ran a job changes nothing.
    let ci = std::fs::read_to_string(&config).unwrap();
    let variant = |name: &str, text: String| {
        let (file, out) = (dir.join(format!("{name}.toml")), dir.join(name));
        std::fs::write(&file, text).unwrap();
        let o = experiment_command(&file, &out).output().unwrap();
        assert!(o.status.success(), "{name} failed: {}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let one_thread = variant("one-thread", ci.replace("epochs = 2", "epochs = 2\nthreads = 1"));
    let side_by_side = variant("side-by-side", ci.replace("warm_start = true", "warm_start = true\nmodel_workers = 2"));
    let read = |out: &std::path::Path| std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(read(&side_by_side), read(&one_thread), "side by side differs from one at a time");
    let ckpt = side_by_side.join("models/door-gp-ucb-random-model0-L3.safetensors");
    let (_, info) = articulate::prior::load_checkpoint(&ckpt, None, &c, tch::Device::Cpu).unwrap();
    assert_eq!(info.provenance.training.expect("recorded").threads, 1, "a worker's training records its one thread");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The closed loop (experiments/ci-continual.toml): GP-UCB on the first block, CPP with the
/// first retrain's prior after it, every executed interaction in the data, the curve in
/// results.json's schema; a kill (the last stream line torn, the last retrain and evaluation
/// gone) resumes to the same bytes; two shards and a merge equal one process.
#[test]
fn the_closed_loop_runs_resumes_to_the_same_bytes_and_shards() {
    let dir = std::env::temp_dir().join(format!("articulate-continual-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/ci-continual.toml");
    let continual = |out: &std::path::Path, extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
            .arg("continual")
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "continual failed: {}", String::from_utf8_lossy(&o.stderr));
    };
    let files = |out: &std::path::Path| {
        ["curve.csv", "stream.csv", "stream/slider.jsonl", "models/slider-after4.safetensors"].map(|f| std::fs::read(out.join(f)).unwrap())
    };
    continual(&dir, &[]);
    let first = files(&dir);
    let results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let curve = results["domains"]["slider"]["curve"].as_array().unwrap();
    assert_eq!(curve.len(), 2, "a retrain after 2 and after 4 mechanisms");
    for key in ["mechanisms", "interactions_spent", "cpp_median", "cpp_q75", "nn_only_success_rate", "cpp_t_success_rate"] {
        assert!(curve.iter().all(|p| p[key].is_number()), "{key}");
    }
    assert!(results["git_hash"].is_string() && results["seeds"]["evaluation"] == 1_000_000);
    let stream: Vec<articulate::experiment::continual::StreamMechanism> =
        std::fs::read_to_string(dir.join("stream/slider.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let agents: Vec<_> = stream.iter().map(|s| (s.agent.name(), s.prior_from)).collect();
    assert_eq!(agents, [("gp-ucb", 0), ("gp-ucb", 0), ("cpp", 2), ("cpp", 2)]);
    let spent: usize = stream.iter().map(|s| s.results.len()).sum();
    assert_eq!(curve[1]["interactions_spent"], spent);
    for s in &stream {
        // Tests (one per exploration action, one more) + exploration actions + 2 random actions.
        let explored = s.outcome.interactions;
        assert_eq!(s.results.len(), s.outcome.tests + explored + 2, "mechanism {}", s.index);
    }
    let (_, info) =
        articulate::prior::load_checkpoint(&dir.join("models/slider-after4.safetensors"), None, &Default::default(), tch::Device::Cpu)
            .unwrap();
    assert!(info.provenance.initialised_from.unwrap().ends_with("slider-after2.safetensors"), "a warm start");
    let stream_matched =
        stream.iter().flat_map(|s| &s.results).filter(|r| r.action.policy == articulate::action::PolicyType::Prismatic).count();
    assert_eq!(info.provenance.interactions, Some(stream_matched), "every matched interaction is training data");
    // A kill: the last stream mechanism's line torn, the last retrain and its evaluation gone.
    let jsonl = dir.join("stream/slider.jsonl");
    let text = std::fs::read_to_string(&jsonl).unwrap();
    std::fs::write(&jsonl, &text[..text.len() - 40]).unwrap();
    for f in ["models/slider-after4.safetensors", "units/slider-after4-eval1000000.json", "curve.csv"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    continual(&dir, &[]);
    assert!(files(&dir) == first, "the resumed loop differs from the uninterrupted one");
    let sharded = dir.with_extension("sharded");
    let _ = std::fs::remove_dir_all(&sharded);
    continual(&sharded, &["--shard", "0/2"]);
    continual(&sharded, &["--shard", "1/2"]);
    continual(&sharded, &["--merge"]);
    assert!(files(&sharded) == first, "sharded + merged differs from one process");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&sharded);
}

// ---------------------------------------------------------------------------------------------
// Agents on a fixed set of novel sliders: the ordering the method rests on, and determinism

#[test]
fn cpp_beats_gp_ucb_beats_random_on_sliders_and_repeats_exactly() {
    let dir = std::env::temp_dir().join(format!("articulate-agents-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let evaluate_with = |agent: &str, file: &str, extra: &[&str]| -> serde_json::Value {
        let path = dir.join(file);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
            .args(["evaluate", "--domain", "slider", "--agent", agent, "--seed-start", "1000000", "--count", "30"])
            .args(extra)
            .arg("--json")
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{agent}: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    };
    let evaluate = |agent: &str, file: &str| evaluate_with(agent, file, &[]);
    // CPP uses the shipped prior (L = 100, M = 100, GP-UCB data), as `evaluate` does by default.
    let (cpp, gp, random) = (evaluate("cpp", "cpp.json"), evaluate("gp-ucb", "gp.json"), evaluate("random", "random.json"));
    let summary = |v: &serde_json::Value| -> articulate::experiment::Summary { serde_json::from_value(v["summary"].clone()).unwrap() };
    let (c, g, r) = (summary(&cpp), summary(&gp), summary(&random));
    for (name, [c, g, r]) in [("median", [c.median, g.median, r.median]), ("mean", [c.mean, g.mean, r.mean])] {
        assert!(c < g, "{name}: CPP {c} vs GP-UCB {g}");
        assert!(g < r, "{name}: GP-UCB {g} vs Random {r}");
    }
    assert_eq!(cpp["per_mechanism"].as_array().unwrap().len(), 30);
    assert!(cpp["config"]["counting"].as_str().unwrap().contains("before the best-estimate test"));
    // The same seeds twice: byte-identical results files.
    evaluate("cpp", "cpp-again.json");
    assert_eq!(std::fs::read(dir.join("cpp.json")).unwrap(), std::fs::read(dir.join("cpp-again.json")).unwrap());
    // An ensemble of the shipped prior with itself is that prior, session for session.
    let shipped = "assets/priors/slider.safetensors";
    let twice = evaluate_with("cpp", "cpp-ensemble.json", &["--prior", shipped, "--prior", shipped]);
    assert_eq!(twice["per_mechanism"], cpp["per_mechanism"]);
    assert_eq!(twice["config"]["evaluate"]["prior"], format!("{shipped} + {shipped}"));
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------
// Shipped priors

/// The shipped priors agree with their manifest (what `articulate priors` checks): each file
/// loads for its domain and records the L, epochs, augmentation, optimum weight, image pooling
/// and validation MSE the manifest says; no file is unlisted. The chained tiers record the link
/// they started from. A doctored manifest is caught, field by field.
#[test]
fn shipped_priors_agree_with_their_manifest() {
    use articulate::prior::manifest::Manifest;
    let c = Config::default();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/priors");
    let manifest = Manifest::load(&root).unwrap();
    let tiers: std::collections::BTreeSet<&str> = manifest.priors.iter().map(|e| e.tier.as_str()).collect();
    assert_eq!(tiers.into_iter().collect::<Vec<_>>(), ["best", "faithful-L100", "paper-plus-L100", "realistic", "realistic-L100"]);
    let found = manifest.check(&root, &c);
    assert!(found.is_empty(), "{found:?}");
    for e in &manifest.priors {
        let (_, info) = articulate::prior::load_checkpoint(&root.join(&e.file), Some(e.domain), &c, tch::Device::Cpu).unwrap();
        let from = info.provenance.initialised_from.unwrap_or_default();
        let chained = e.image_pool == 2;
        assert_eq!(!from.is_empty(), chained, "{}: initialised from {from:?}", e.file.display());
    }
    let mut doctored = manifest.clone();
    doctored.priors[0].epochs += 1;
    doctored.priors[1].best_validation_mse *= 2.0;
    let found = doctored.check(&root, &c);
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[0].what.starts_with("epochs: the checkpoint records 40"), "{}", found[0]);
    assert!(found[1].what.starts_with("best_validation_mse"), "{}", found[1]);
    // The CLI lists them and exits 0 while they agree.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate")).arg("priors").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let listed = String::from_utf8_lossy(&o.stdout);
    let rows = listed.lines().filter(|l| l.starts_with("| ") && l.contains(".safetensors"));
    assert_eq!(rows.count(), manifest.priors.len(), "{listed}");
    // A tier the manifest lacks is refused, naming the tiers it has.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate")).args(["priors", "--tier", "realistc"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("(tiers: best, paper-plus-L100, faithful-L100, realistic, realistic-L100)"), "{err}");
}

/// `prior-map` draws the explorer's disc: null outside it, and on a slider the shipped prior
/// opens zero-shot (1,000,002, the README's help screenshot) its peak lies along the ground
/// truth's axis (angle = motion direction; either way along it, as the prior's two lobes do: the
/// slider opens both ways from its rest), at |q| of at least the truth's (a longer push along the
/// track moves the handle its whole range too).
#[test]
fn prior_map_is_the_explorers_disc_and_peaks_along_the_truth() {
    let path = std::env::temp_dir().join(format!("articulate-prior-map-{}.json", std::process::id()));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate"))
        .args(["prior-map", "--domain", "slider", "--seed", "1000002", "--size", "41", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let n = 41;
    let values = v["values"].as_array().unwrap();
    assert_eq!(values.len(), n * n);
    let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
    for (k, value) in values.iter().enumerate() {
        let (u, w) = (((k % n) as f64 + 0.5) / n as f64, ((k / n) as f64 + 0.5) / n as f64);
        let inside = (2.0 * u - 1.0).hypot(2.0 * w - 1.0) <= 1.0;
        assert_eq!(value.is_null(), !inside, "pixel {k}");
        if let Some(x) = value.as_f64() {
            assert!(x.is_finite());
            if x > best.0 {
                best = (x, u, w);
            }
        }
    }
    let truth = v["ground_truth_uv"].as_array().unwrap();
    let (tu, tv) = (truth[0].as_f64().unwrap(), truth[1].as_f64().unwrap());
    let polar = |u: f64, w: f64| ((1.0 - 2.0 * w).atan2(2.0 * u - 1.0), (2.0 * u - 1.0).hypot(1.0 - 2.0 * w));
    let ((peak_angle, peak_r), (truth_angle, truth_r)) = (polar(best.1, best.2), polar(tu, tv));
    use std::f64::consts::{FRAC_PI_2, PI};
    let gap = (peak_angle - truth_angle + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    assert!(
        gap.abs() < 0.15 && peak_r > truth_r - 0.05,
        "peak at angle {peak_angle:.3} r {peak_r:.2}, truth {truth_angle:.3} r {truth_r:.2}"
    );
    assert!(v["provenance"].as_str().unwrap().starts_with("L = 500"), "{}", v["provenance"]);
    let _ = std::fs::remove_file(&path);
}

/// The pre-trained GP end to end at toy scale: data, the no-image prior (`train --no-image`,
/// recorded in the checkpoint), one kernel across the mechanisms (`pretrain-kernel`, a valid
/// `[gp]` config with positive values), then the reference's CPP on that mean and kernel, and
/// the `pretrained-gp` agent on the prior file that carries the same kernel.
#[test]
fn the_pretrained_gp_pipeline_runs_from_data_to_evaluation() {
    let dir = std::env::temp_dir().join(format!("articulate-pretrained-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_articulate")).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        o
    };
    let p = |name: &str| dir.join(name).to_string_lossy().to_string();
    run(&["collect", "--domain", "slider", "--mechanisms", "4", "--interactions", "12", "--out", &p("data")]);
    run(&["train", "--data", &p("data"), "--epochs", "2", "--threads", "1", "--no-image", "--out", &p("blind.safetensors")]);
    let (net, _) = articulate::prior::load_checkpoint(&dir.join("blind.safetensors"), None, &Config::default(), tch::Device::Cpu).unwrap();
    assert!(net.blind, "the checkpoint records the no-image control");
    run(&["pretrain-kernel", "--data", &p("data"), "--prior", &p("blind.safetensors"), "--out", &p("kernel.toml")]);
    let text = std::fs::read_to_string(dir.join("kernel.toml")).unwrap();
    let config: Config = toml::from_str(&text).unwrap();
    config.validate().unwrap();
    let gp = &config.gp;
    assert!(gp.signal_variance > 0.0 && gp.noise_variance > 0.0 && gp.prismatic_length_scales.iter().all(|l| *l > 0.0), "{text}");
    assert_ne!(gp.prismatic_length_scales, Config::default().gp.prismatic_length_scales, "fitted, not the reference's");
    let o = run(&[
        "--config",
        &p("kernel.toml"),
        "evaluate",
        "--domain",
        "slider",
        "--agent",
        "cpp",
        "--prior",
        &p("blind.safetensors"),
        "--count",
        "2",
    ]);
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(out["config"]["resolved"]["gp"]["signal_variance"].as_f64().unwrap(), gp.signal_variance);
    // The agent kind: the kernel carried in the prior's file gives the same sessions.
    run(&["pretrain-kernel", "--data", &p("data"), "--prior", &p("blind.safetensors"), "--out", &p("pretrained.safetensors")]);
    let (net, _) =
        articulate::prior::load_checkpoint(&dir.join("pretrained.safetensors"), None, &Config::default(), tch::Device::Cpu).unwrap();
    let carried = net.pretrained_kernel.expect("the kernel travels in the prior file");
    assert_eq!((carried.signal_variance, &carried.length_scales), (gp.signal_variance, &gp.prismatic_length_scales));
    let agent = |prior: &str| {
        let args = ["evaluate", "--domain", "slider", "--agent", "pretrained-gp", "--prior", prior, "--count", "2"];
        std::process::Command::new(env!("CARGO_BIN_EXE_articulate")).args(args).output().unwrap()
    };
    let o = agent(&p("pretrained.safetensors"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let kind: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(kind["per_mechanism"], out["per_mechanism"], "pretrained-gp = cpp under the pre-trained kernel");
    // A prior without a kernel: a clear error naming the command that makes one.
    let o = agent(&p("blind.safetensors"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("pretrain-kernel") && !err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
