//! States that come and go during a pass ([`Aiding::state_spans`]): a source of heights
//! with an unknown offset that is new in each of its spans (as a carrier-phase ambiguity
//! is new after each cycle slip), its one offset state added at each span's start and
//! removed at its end, in the forward pass, the reverse pass and their combination.

use super::baro::BaroHeight;
use super::*;
use crate::alignment::StaticDetector;
use crate::blocks::{AccelBias, ErrorBlock, GaussMarkov, GyroDrift};
use crate::error_model::{BlockKind, CoreNoise};
use crate::filter::{run_with, Decimated, Epoch, FilterConfig, InitialUncertainty};
use crate::mechanization::Direction;
use crate::sim::{self, GnssConfig, ImuGrid, SensorErrors, Site, SurveyProfileConfig, TriadErrors};
use crate::smoother::{Control, Merge, PassHalf, PassStore};
use std::sync::atomic::{AtomicBool, AtomicUsize};

const OFFSET: BlockKind = BlockKind::Aiding("height_offset");
const PRIOR_SD: f64 = 5.0;
const NOISE_SD: f64 = 0.05;

/// The offset: a random constant with a prior of [`PRIOR_SD`].
struct Offset(GaussMarkov);

impl ErrorBlock for Offset {
    fn name(&self) -> &'static str {
        "height_offset"
    }
    fn kind(&self) -> BlockKind {
        OFFSET
    }
    fn dim(&self) -> usize {
        1
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
}

/// Heights of the IMU plus the offset of the span they fall in.
struct OffsetHeights {
    epochs: Vec<BaroHeight>,
    /// Start, end (s) and true offset (m) of each span.
    spans: Vec<(f64, f64, f64)>,
}

impl<const N: usize> Aiding<N> for OffsetHeights {
    fn name(&self) -> &'static str {
        "offset_heights"
    }
    fn epochs(&mut self, _t0: f64, _t1: f64) -> Vec<f64> {
        self.epochs.iter().map(|e| e.time).collect()
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let est = ctx.layout.extra_slot(OFFSET).map_or(0.0, |s| ctx.correction.extra[s]);
        let o = ctx.layout.offset(OFFSET);
        Some(Linearization::One(baro::linearize::<N>(
            ctx.state,
            est,
            &self.epochs[epoch],
            o,
        )))
    }
    fn state_spans(&self) -> Vec<StateSpan> {
        self.spans
            .iter()
            .map(|&(start, end, _)| StateSpan {
                block: OFFSET,
                state: 0,
                start,
                end,
                sd: PRIOR_SD,
            })
            .collect()
    }
}

/// A tactical-grade IMU.
fn errors() -> SensorErrors {
    SensorErrors {
        gyro: TriadErrors {
            bias_sd: 0.05 * std::f64::consts::PI / 180.0 / 3600.0,
            gm_beta: 3.5e-4,
            gm_sigma2: 1e-17,
            random_walk: 0.005 * std::f64::consts::PI / 180.0 / 60.0,
            scale_sd: 0.0,
        },
        accel: TriadErrors {
            bias_sd: 3e-4,
            gm_beta: 5.4e-4,
            gm_sigma2: 4e-10,
            random_walk: 0.01 / 60.0,
            scale_sd: 0.0,
        },
    }
}

struct Flight {
    sim: sim::Simulation,
    gnss: Vec<GnssPosition>,
    lever: Vector3<f64>,
    spans: Vec<(f64, f64, f64)>,
}

fn flight() -> Flight {
    let lever = Vector3::new(0.3, -0.1, -1.2);
    let cfg = sim::SimulationConfig {
        profile: SurveyProfileConfig {
            duration_s: 900.0,
            rest_s: 100.0,
            ..Default::default()
        },
        site: Site {
            lat: 47.1f64.to_radians(),
            lon: 11.4f64.to_radians(),
            height: 600.0,
        },
        grid: ImuGrid {
            time0: 200_000.0,
            rate_hz: 50.0,
            offset_s: 0.0,
            window: (0.0, 900.0),
        },
        gnss_rate_hz: 1.0,
        gnss: GnssConfig {
            sigma_horizontal_m: 0.02,
            sigma_vertical_m: 0.5,
            lever_arm_b: lever,
            ..Default::default()
        },
        errors: errors(),
        seed: 21,
        event_times: Vec::new(),
    };
    let sim = sim::simulate(&cfg).unwrap();
    // Heights 0.5 m noisy from GNSS: the offsets are learnt from GNSS and the spans' own
    // 5 cm heights together.
    let gnss = sim
        .gnss
        .iter()
        .map(|g| GnssPosition {
            time: g.time,
            lat: g.lat,
            lon: g.lon,
            height: g.height,
            sd_neu: Vector3::new(0.02, 0.02, 0.5),
            cov_ne_ed_dn: Vector3::zeros(),
        })
        .collect();
    let t0 = sim.imu[0].time;
    let spans = vec![
        (t0 + 150.0, t0 + 330.0, 3.1),
        (t0 + 340.0, t0 + 600.0, -4.2),
        (t0 + 650.0, t0 + 820.0, 1.7),
    ];
    Flight {
        sim,
        gnss,
        lever,
        spans,
    }
}

impl Flight {
    /// The source: 2 Hz heights, a quarter second into each span, with 5 cm of noise
    /// (a fixed pseudo-random sequence).
    fn source(&self) -> OffsetHeights {
        let mut epochs = Vec::new();
        let mut u = 0.5f64;
        for &(a, b, offset) in &self.spans {
            let mut t = a + 0.25;
            while t <= b {
                let i = self.sim.truth.partition_point(|x| x.time < t);
                let tr = self.sim.truth[i];
                u = (u * 997.0 + 0.123).fract();
                epochs.push(BaroHeight {
                    time: tr.time,
                    height: tr.height + offset + NOISE_SD * 3f64.sqrt() * (2.0 * u - 1.0),
                    sd: NOISE_SD,
                });
                t += 0.5;
            }
        }
        OffsetHeights {
            epochs,
            spans: self.spans.clone(),
        }
    }

    fn layout(&self) -> StateLayout {
        let gm = |t: &TriadErrors| GaussMarkov {
            beta: t.gm_beta,
            sigma2: t.gm_sigma2,
            turn_on_sd: t.bias_sd,
        };
        let e = &errors();
        StateLayout::new(vec![
            Box::new(AccelBias(gm(&e.accel))),
            Box::new(GyroDrift(gm(&e.gyro))),
            Box::new(Offset(GaussMarkov {
                beta: 0.0,
                sigma2: 0.0,
                turn_on_sd: PRIOR_SD,
            })),
        ])
        .unwrap()
    }

    fn config(&self) -> FilterConfig {
        let e = errors();
        let mut c = FilterConfig::with_defaults(
            CoreNoise::isotropic(e.accel.random_walk, e.gyro.random_walk),
            self.lever,
        );
        let imu = &self.sim.imu;
        c.static_intervals = crate::alignment::detect_static(imu, &self.gnss, &[], &StaticDetector::default());
        c
    }

    /// The true state at the first (forward) or last (reverse) epoch, and its sigmas.
    fn start(&self, direction: Direction) -> (NavState, InitialUncertainty) {
        let tr = match direction {
            Direction::Forward => self.sim.truth[0],
            Direction::Backward => self.sim.truth[self.sim.truth.len() - 1],
        };
        let s = NavState {
            time: tr.time,
            lat: tr.lat,
            lon: tr.lon,
            height: tr.height,
            v_n: tr.v_n,
            q_nb: crate::attitude::quat_from_euler(&tr.euler),
        };
        let sd = InitialUncertainty {
            position_m: Vector3::repeat(0.05),
            velocity_mps: Vector3::repeat(0.01),
            attitude_rad: Vector3::new(2e-4, 2e-4, 2e-3),
            alignment_coupling: None,
            gyro_drift: None,
            position_from_antenna: None,
        };
        (s, sd)
    }
}

/// Which span `t` is in, if any.
fn span_of(spans: &[(f64, f64, f64)], t: f64) -> Option<(f64, f64, f64)> {
    spans.iter().copied().find(|&(a, b, _)| t >= a && t <= b)
}

/// Every output epoch: the offset state exists exactly within the spans (sd zero and
/// estimate zero outside), starts fresh at each span's first epoch (forward) or last
/// (reverse), and ends each span near the truth.
fn check_pass(epochs: &[Epoch], layout: &StateLayout, spans: &[(f64, f64, f64)], forward: bool) {
    let (i, slot) = (layout.offset(OFFSET).unwrap(), layout.extra_slot(OFFSET).unwrap());
    for e in epochs {
        let t = e.state.time;
        match span_of(spans, t) {
            None => assert!(e.sd[i] == 0.0 && e.correction.extra[slot] == 0.0, "{t}: {}", e.sd[i]),
            Some(_) => assert!(e.sd[i] > 0.0, "{t}"),
        }
    }
    for &(a, b, truth) in spans {
        let inside: Vec<&Epoch> = epochs
            .iter()
            .filter(|e| e.state.time >= a && e.state.time <= b)
            .collect();
        let (first, last) = if forward {
            (inside[0], inside[inside.len() - 1])
        } else {
            (inside[inside.len() - 1], inside[0])
        };
        assert_eq!(first.sd[i], PRIOR_SD, "fresh at the span's start");
        let est = last.correction.extra[slot];
        println!("span {a:.0}: offset {est:.4} m (true {truth}), sd {:.4}", last.sd[i]);
        assert!(
            (est - truth).abs() < 3.0 * last.sd[i] && last.sd[i] < 0.05,
            "{est} {}",
            last.sd[i]
        );
    }
}

#[test]
fn a_state_added_and_removed_in_its_spans_in_both_passes_and_smoothed() {
    const N: usize = 18;
    let f = flight();
    let layout = f.layout();
    assert_eq!(layout.capacity(), N);
    let cfg = f.config();
    let input = Inputs {
        gnss: &f.gnss,
        ..Inputs::default()
    };
    let imu = &f.sim.imu;
    let n = imu.len();
    // Forward, storing for the combination; reverse, combining.
    let (stop, done) = (AtomicBool::new(false), AtomicUsize::new(0));
    let control = || Control {
        stop: &stop,
        done: &done,
        total: n,
    };
    let mut fwd = PassHalf::storing(
        &layout,
        true,
        Decimated::new(n, 5),
        PassStore::<N>::new(0, true, 1 << 30),
        n,
        None,
        control(),
    );
    let (s0, sd0) = f.start(Direction::Forward);
    let inn_f = run_with(
        Direction::Forward,
        &layout,
        &cfg,
        imu,
        &input,
        &s0,
        &sd0,
        &mut fwd,
        vec![Box::new(f.source())],
    )
    .unwrap();
    let (own_f, store, _) = fwd.into_parts();
    let merge = Merge::new(store.unwrap(), false, Decimated::new(n, 5), None);
    let mut rev = PassHalf::merging(&layout, false, Decimated::new(n, 5), merge, control());
    let (s1, sd1) = f.start(Direction::Backward);
    run_with(
        Direction::Backward,
        &layout,
        &cfg,
        imu,
        &input,
        &s1,
        &sd1,
        &mut rev,
        vec![Box::new(f.source())],
    )
    .unwrap();
    let (own_b, _, merge) = rev.into_parts();
    let (forward, reverse) = (own_f.into_epochs(), own_b.into_epochs());
    let smoothed = merge.unwrap().smoothed.into_epochs();
    // Every height used (the state existed at each of them).
    let k = inn_f.names.iter().position(|n| *n == "offset_heights").unwrap();
    let used: Vec<_> = inn_f.records.iter().filter(|r| r.source as usize == k).collect();
    assert_eq!(used.len(), f.source().epochs.len());
    assert!(used.iter().filter(|r| r.accepted).count() as f64 > 0.99 * used.len() as f64);
    check_pass(&forward, &layout, &f.spans, true);
    check_pass(&reverse, &layout, &f.spans, false);
    // Smoothed: the state exists where both passes have it, better known than by either,
    // its estimate honest over every span.
    let (i, slot) = (layout.offset(OFFSET).unwrap(), layout.extra_slot(OFFSET).unwrap());
    let mut z2 = (0.0, 0usize);
    for ((s, a), b) in smoothed.iter().zip(&forward).zip(&reverse) {
        let t = s.state.time;
        assert_eq!(t, a.state.time);
        match span_of(&f.spans, t) {
            None => assert!(s.sd[i] == 0.0 && s.correction.extra[slot] == 0.0, "{t}"),
            Some((_, _, truth)) => {
                assert!(s.sd[i] <= a.sd[i].min(b.sd[i]) * (1.0 + 1e-9), "{t}");
                z2.0 += ((s.correction.extra[slot] - truth) / s.sd[i]).powi(2);
                z2.1 += 1;
            }
        }
    }
    let ratio = (z2.0 / z2.1 as f64).sqrt();
    println!("smoothed offsets: rms(error / sd) {ratio:.2} over {} epochs", z2.1);
    assert!(ratio > 0.2 && ratio < 2.0, "{ratio}");
}

#[test]
fn bad_spans_are_refused_by_name() {
    let f = flight();
    let layout = f.layout();
    let cfg = f.config();
    let input = Inputs {
        gnss: &f.gnss,
        ..Inputs::default()
    };
    let (s0, sd0) = f.start(Direction::Forward);
    let refused = |spans: Vec<(f64, f64, f64)>, layout: &StateLayout| {
        let mut src = f.source();
        src.spans = spans;
        let mut sink = Decimated::new(f.sim.imu.len(), 1000);
        run_with::<18, _>(
            Direction::Forward,
            layout,
            &cfg,
            &f.sim.imu,
            &input,
            &s0,
            &sd0,
            &mut sink,
            vec![Box::new(src)],
        )
        .unwrap_err()
        .to_string()
    };
    let t0 = f.sim.imu[0].time;
    let e = refused(vec![(t0 + 10.0, t0 + 20.0, 0.0), (t0 + 20.0, t0 + 30.0, 0.0)], &layout);
    assert!(e.contains("overlap or touch"), "{e}");
    let e = refused(vec![(t0 + 20.0, t0 + 10.0, 0.0)], &layout);
    assert!(e.starts_with("offset_heights:") && e.contains("in order"), "{e}");
    let plain = StateLayout::new(vec![]).unwrap();
    let e = refused(vec![(t0 + 10.0, t0 + 20.0, 0.0)], &plain);
    assert!(e.contains("a block the layout lacks"), "{e}");
}
