//! Every ending of a concurrent pair of passes ends every thread: the passes, their
//! combining threads and the starting thread meet by [`Meeting`], and whatever ends one
//! of them — the end of its epochs (also when its first claim took the whole record), its
//! own error, a panic, a failing or panicking solution sink, a failed split — releases the
//! others. Each scenario runs on synthetic epochs of a short record under a time limit of
//! its own: a wait without its counterpart fails the test instead of hanging it.

use super::*;
use crate::filter::{SolutionSample, SolutionSink};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Epochs of the record: fewer than [`CLAIM_EPOCHS`], so a pass's first claim takes all.
const EPOCHS: usize = 2000;
/// Every scenario must end within this time.
const LIMIT: Duration = Duration::from_secs(20);

/// The same state, covariance and sample at every epoch (the combination then returns
/// the forward state: what is checked is who ends, not the numbers).
struct Record {
    layout: StateLayout,
    states: Vec<NavState>,
    samples: Vec<ImuSample>,
    p: SMatrix<f64, 9, 9>,
    correction: ImuCorrection,
    stop: AtomicBool,
    done: [AtomicUsize; 2],
}

impl Record {
    fn leaked() -> &'static Self {
        let states = (0..EPOCHS)
            .map(|k| NavState {
                time: k as f64 * 0.01,
                lat: 0.84,
                lon: 0.29,
                height: 180.0,
                ..NavState::default()
            })
            .collect();
        let samples = (0..EPOCHS)
            .map(|k| ImuSample {
                time: k as f64 * 0.01,
                dtheta_b: Vector3::zeros(),
                dv_b: Vector3::new(0.0, 0.0, -0.098),
            })
            .collect();
        Box::leak(Box::new(Self {
            layout: StateLayout::new(Vec::new()).expect("the nine states"),
            states,
            samples,
            p: SMatrix::identity() * 1e-2,
            correction: ImuCorrection::default(),
            stop: AtomicBool::new(false),
            done: [AtomicUsize::new(0), AtomicUsize::new(0)],
        }))
    }

    fn view(&self, k: usize) -> EpochView<'_, 9> {
        EpochView {
            index: k,
            state: &self.states[k],
            correction: &self.correction,
            p: &self.p,
            p_version: 1,
            sample: &self.samples[k],
            dt: 0.01,
        }
    }
}

/// How a pass, or the solution sink, ends.
#[derive(Clone, Copy, Debug)]
enum End {
    /// Runs to its end.
    Runs,
    /// Fails with its own error before the epoch (or sample) of this count.
    FailsAt(usize),
    /// Panics there.
    PanicsAt(usize),
}

impl End {
    fn at(self, count: usize) -> Result<(), CoreError> {
        match self {
            End::FailsAt(j) if j == count => Err(CoreError::Output("own failure".into())),
            End::PanicsAt(j) if j == count => panic!("deliberate panic at {count}"),
            _ => Ok(()),
        }
    }
}

/// A solution part that counts what it receives and ends as told.
struct Counting {
    received: Arc<Mutex<Vec<usize>>>,
    end: End,
}

impl SolutionSink for Counting {
    fn sample(&mut self, s: &SolutionSample<'_>) -> Result<(), CoreError> {
        let mut r = self.received.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let count = r.len();
        drop(r);
        self.end.at(count)?;
        r = self.received.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        r.push(s.index);
        Ok(())
    }
}

/// One scenario: which pass starts first and how far it comes before the other starts,
/// how each pass ends, whether there is a solution sink and how it (or its split) ends.
#[derive(Clone, Copy, Debug)]
struct Scenario {
    first_is_forward: bool,
    /// Epochs the first pass shows before the other starts (`EPOCHS`: all of them).
    lead: usize,
    forward: End,
    reverse: End,
    /// A solution sink, split at the meeting, ending as told.
    solution: Option<End>,
    split_fails: bool,
}

impl Scenario {
    const PLAIN: Self = Self {
        first_is_forward: true,
        lead: 0,
        forward: End::Runs,
        reverse: End::Runs,
        solution: None,
        split_fails: false,
    };
}

type Combination = Result<Option<Merge<9>>, CoreError>;

/// What every thread of a scenario brought back.
struct Outcome {
    forward: Combination,
    reverse: Combination,
    combiners: Vec<Combination>,
    received: Vec<usize>,
}

impl Outcome {
    /// Epochs combined into the smoothed solution, by both passes or their combiners.
    fn smoothed(&self) -> usize {
        [&self.forward, &self.reverse]
            .into_iter()
            .chain(&self.combiners)
            .filter_map(|c| c.as_ref().ok().and_then(Option::as_ref))
            .map(|m| {
                assert!(m.is_complete(), "a combination left stored epochs");
                m.smoothed.clone().into_epochs().len()
            })
            .sum()
    }

    fn errors(&self) -> Vec<&CoreError> {
        [&self.forward, &self.reverse]
            .into_iter()
            .chain(&self.combiners)
            .filter_map(|c| c.as_ref().err())
            .collect()
    }

    /// The error that is not a knock-on (the threads that failed on their own all failed
    /// with it: both parts of a failing sink, say).
    fn own_error(&self) -> &CoreError {
        let errors = self.errors();
        let own: Vec<&CoreError> = errors.iter().copied().filter(|e| !is_knock_on(e)).collect();
        assert!(!own.is_empty(), "an error of its own: {errors:?}");
        assert!(own.iter().all(|e| *e == own[0]), "one error of its own: {errors:?}");
        own[0]
    }
}

fn pass(
    r: &'static Record,
    meeting: &'static Meeting<9>,
    forward: bool,
    end: End,
    offload: Option<Offload<9>>,
) -> Combination {
    let control = Control {
        stop: &r.stop,
        done: &r.done[usize::from(forward)],
        total: EPOCHS,
    };
    let handover = Handover {
        meeting,
        smoothed: Decimated::new(EPOCHS, 1),
    };
    let (first, until) = if forward { (0, 0) } else { (EPOCHS - 1, EPOCHS) };
    let store = PassStore::new(first, forward, 1 << 20);
    let own = Decimated::new(EPOCHS, 100);
    let half = PassHalf::storing(&r.layout, forward, own, store, until, Some(handover), control).offloading(offload);
    let (_, half) = half.run(meeting, |s| {
        for count in 0..EPOCHS {
            end.at(count)?;
            let k = if forward { count } else { EPOCHS - 1 - count };
            s.epoch(&r.view(k))?;
        }
        Ok(())
    })?;
    Ok(half.into_parts().2)
}

fn joined(h: JoinHandle<Combination>, what: &str) -> Combination {
    h.join()
        .unwrap_or_else(|p| Err(crate::pipeline::panic_error(what, p.as_ref())))
}

/// Runs `s` as the pipeline runs a concurrent pair (the starting thread answering the
/// split), on a thread of its own; fails the test unless every thread ends within
/// [`LIMIT`].
fn run(s: Scenario) -> Outcome {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(conduct(s));
    });
    match rx.recv_timeout(LIMIT) {
        Ok(outcome) => outcome,
        Err(_) => panic!("{s:?}: not ended within {LIMIT:?} (a thread waits for ever)"),
    }
}

fn conduct(s: Scenario) -> Outcome {
    let r = Record::leaked();
    let meeting: &'static Meeting<9> = Box::leak(Box::new(Meeting::new(EPOCHS, s.solution.is_some())));
    let received = Arc::new(Mutex::new(Vec::new()));
    let mut combiners = Vec::new();
    let mut offloads = [None, None];
    if s.solution.is_some() {
        for o in &mut offloads {
            let (off, comb) = offload::<9>();
            *o = Some(off);
            combiners.push(std::thread::spawn(move || comb.run(&r.layout, &r.samples, meeting)));
        }
    }
    let [off_f, off_r] = offloads;
    let start = |forward: bool, off: Option<Offload<9>>| {
        let end = if forward { s.forward } else { s.reverse };
        Some(std::thread::spawn(move || pass(r, meeting, forward, end, off)))
    };
    let (mut hf, mut hr) = (None, None);
    let (first, second) = if s.first_is_forward {
        hf = start(true, off_f);
        (&hf, off_r)
    } else {
        hr = start(false, off_r);
        (&hr, off_f)
    };
    let lead_done = &r.done[usize::from(s.first_is_forward)];
    let t0 = Instant::now();
    while lead_done.load(Ordering::Relaxed) < s.lead
        && !first.as_ref().is_some_and(JoinHandle::is_finished)
        && t0.elapsed() < LIMIT
    {
        std::thread::sleep(Duration::from_millis(1));
    }
    if s.first_is_forward {
        hr = start(false, second);
    } else {
        hf = start(true, second);
    }
    let (hf, hr) = (hf.expect("started"), hr.expect("started"));
    while !(hf.is_finished() && hr.is_finished()) {
        if meeting.split_request(Duration::from_millis(5)).is_some() {
            if s.split_fails {
                meeting.fail();
                continue;
            }
            let end = s.solution.expect("a split is asked only of a sink");
            let part = |end| {
                Box::new(Counting {
                    received: Arc::clone(&received),
                    end,
                }) as Box<dyn SolutionSink + Send>
            };
            meeting.provide([part(end), part(end)]);
        }
    }
    let forward = joined(hf, "the forward pass");
    let reverse = joined(hr, "the reverse pass");
    let combiners = combiners.into_iter().map(|h| joined(h, "a combining thread")).collect();
    let received = received
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .clone();
    Outcome {
        forward,
        reverse,
        combiners,
        received,
    }
}

#[test]
fn a_pass_whose_first_claim_takes_the_whole_record_hands_over_at_its_end() {
    // Either pass, finishing its epochs while the other has not started (the other's
    // store then empty) or as they start together; with and without a solution sink.
    for first_is_forward in [true, false] {
        for lead in [EPOCHS, EPOCHS / 2, 0] {
            for solution in [None, Some(End::Runs)] {
                let s = Scenario {
                    first_is_forward,
                    lead,
                    solution,
                    ..Scenario::PLAIN
                };
                let o = run(s);
                assert!(o.errors().is_empty(), "{s:?}: {:?}", o.errors());
                assert_eq!(o.smoothed(), EPOCHS, "{s:?}");
                if solution.is_some() {
                    let mut got = o.received.clone();
                    got.sort_unstable();
                    assert_eq!(got, (0..EPOCHS).collect::<Vec<_>>(), "{s:?}: every epoch once");
                }
            }
        }
    }
}

#[test]
fn a_failing_pass_ends_the_other_wherever_it_is() {
    // At its first epoch, in the middle, at its last; the other pass ahead (storing all,
    // then waiting at its end), level, or behind.
    for failing_forward in [true, false] {
        for at in [0, EPOCHS / 3, EPOCHS - 1] {
            for (first_is_forward, lead) in [(true, EPOCHS), (false, EPOCHS), (true, 0)] {
                for solution in [None, Some(End::Runs)] {
                    let end = End::FailsAt(at);
                    let s = Scenario {
                        first_is_forward,
                        lead,
                        forward: if failing_forward { end } else { End::Runs },
                        reverse: if failing_forward { End::Runs } else { end },
                        solution,
                        ..Scenario::PLAIN
                    };
                    let o = run(s);
                    assert_eq!(o.own_error(), &CoreError::Output("own failure".into()), "{s:?}");
                    let own = if failing_forward { &o.forward } else { &o.reverse };
                    assert!(own.is_err(), "{s:?}: the failing pass's own error");
                }
            }
        }
    }
}

#[test]
fn a_panicking_pass_becomes_an_error_and_ends_the_other() {
    for panicking_forward in [true, false] {
        for (first_is_forward, lead) in [(!panicking_forward, EPOCHS), (panicking_forward, 0)] {
            for solution in [None, Some(End::Runs)] {
                let end = End::PanicsAt(EPOCHS / 2);
                let s = Scenario {
                    first_is_forward,
                    lead,
                    forward: if panicking_forward { end } else { End::Runs },
                    reverse: if panicking_forward { End::Runs } else { end },
                    solution,
                    ..Scenario::PLAIN
                };
                let o = run(s);
                let e = o.own_error();
                assert!(
                    matches!(e, CoreError::Internal(m) if m.contains("pass panicked: deliberate panic")),
                    "{s:?}: {e}"
                );
            }
        }
    }
}

#[test]
fn a_failing_or_panicking_solution_sink_or_split_ends_every_thread() {
    for lead in [EPOCHS, 0] {
        for first_is_forward in [true, false] {
            let base = Scenario {
                first_is_forward,
                lead,
                ..Scenario::PLAIN
            };
            // The sink fails at its first sample or later: its combining thread's error.
            for at in [0, EPOCHS / 4] {
                let s = Scenario {
                    solution: Some(End::FailsAt(at)),
                    ..base
                };
                let o = run(s);
                assert_eq!(o.own_error(), &CoreError::Output("own failure".into()), "{s:?}");
                let s = Scenario {
                    solution: Some(End::PanicsAt(at)),
                    ..base
                };
                let o = run(s);
                let e = o.own_error();
                assert!(
                    matches!(e, CoreError::Internal(m) if m.contains("combining thread panicked")),
                    "{s:?}: {e}"
                );
            }
            // The starting thread cannot split the sink: both passes stop.
            let s = Scenario {
                solution: Some(End::Runs),
                split_fails: true,
                ..base
            };
            let o = run(s);
            assert!(!o.errors().is_empty(), "{s:?}");
            assert!(o.errors().iter().all(|e| is_knock_on(e)), "{s:?}: {:?}", o.errors());
        }
    }
}
