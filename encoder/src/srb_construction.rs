//! Step 2 of SRB construction (paper Section 4.1.1): in every KD-tree leaf, independently, a
//! seed body of three nodes whose pairwise distances stay within ε, its transforms, then every
//! other node of the leaf that stays within ε under them (eq. 2, 3).
//!
//! Beyond the paper: a leaf is first tried as one body (most leaves of a scene with rigid
//! parts lie inside one part, and one fit settles them at a third of the cost of seeding),
//! the transforms are refitted over all nodes once a body has grown (see `rigid_fit`), and a
//! leaf whose leftovers can seed another body gets a second one, so a leaf that straddles two
//! objects does not lose one of them to the unassigned nodes.
//!
//! All leaves advance together, in rounds: each leaf waits on one question (a fit, a batch of
//! pair tests, the nodes a motion keeps), the round asks every leaf's question of the backend
//! in one batch per kind, and each leaf takes its next step on the answer.

use crate::backend::Backend;
use crate::context::Context;
use crate::error::EncodeError;
use crate::model::Body;
use crate::rigid_fit::{Motion, Transforms};

/// Seed nodes tried per body before a leaf's remaining nodes are given up.
pub const SEED_ATTEMPTS: usize = 4;

/// Output of SRB construction.
pub struct SrbOutput {
    /// The small rigid bodies, leaf by leaf.
    pub srbs: Vec<Body>,
    /// Nodes of no SRB.
    pub unassigned: Vec<u32>,
}

/// Builds the SRBs of all leaves.
/// `on_progress` hears how many leaves are finished, after every round.
pub fn build_srbs(ctx: &Context, backend: &dyn Backend, leaves: &[Vec<u32>], on_progress: &dyn Fn(usize)) -> Result<SrbOutput, EncodeError> {
    let mut growths: Vec<Growth> = leaves.iter().map(|leaf| Growth::new(leaf.clone(), SEED_ATTEMPTS, usize::MAX, true)).collect();
    grow_all(ctx, backend, &mut growths, on_progress)?;
    let mut out = SrbOutput { srbs: Vec::new(), unassigned: Vec::new() };
    for g in growths {
        out.srbs.extend(g.bodies);
        out.unassigned.extend(g.remaining);
    }
    Ok(out)
}

/// Grows one body from the nodes of `pool` (at least three), trying the first
/// `seed_attempts` of them as the seed, if any seed works (UN compression 1's RBD).
pub fn grow_body(ctx: &Context, backend: &dyn Backend, pool: &[u32], seed_attempts: usize) -> Result<Option<Body>, EncodeError> {
    let mut growth = [Growth::new(pool.to_vec(), seed_attempts, 1, false)];
    grow_all(ctx, backend, &mut growth, &|_| {})?;
    let [g] = growth;
    Ok(g.bodies.into_iter().next())
}

/// Where one pool of nodes is in the paper's loop, and the question it waits on.
enum Step {
    /// Whether the whole pool moves as one body: its motion, if it holds every node.
    WholePool,
    /// Which nodes are rigid with seed candidate `remaining[a]`.
    Seed(usize),
    /// The first rigid pair `[j, k]` of the partners of `i` (then `[i, j, k]` is a seed).
    Partners { a: usize, i: u32, pairs: Vec<[u32; 2]> },
    /// The seed's motion, if it holds the seed.
    FitSeed(usize, [u32; 3]),
    /// Which other nodes of the pool the seed's motion keeps.
    Grow([u32; 3], Motion),
    /// The motion fitted over all of a grown body's nodes.
    Refit(Body),
    /// Which nodes of the pool the refitted motion keeps.
    RefitTest(Body, Motion),
    /// No further body.
    Done,
}

/// The backend's answer to a step's question.
enum Answer {
    Motion(Option<Motion>),
    Rigid(Vec<bool>),
    FirstPair(Option<usize>),
    Fits(Vec<bool>),
}

/// The bodies found so far in one pool of nodes, and where its search is.
struct Growth {
    remaining: Vec<u32>,
    bodies: Vec<Body>,
    step: Step,
    seed_attempts: usize,
    max_bodies: usize,
}

impl Growth {
    fn new(pool: Vec<u32>, seed_attempts: usize, max_bodies: usize, whole_pool_first: bool) -> Growth {
        let step = if whole_pool_first && pool.len() >= 3 { Step::WholePool } else { Step::Seed(0) };
        let mut g = Growth { remaining: pool, bodies: Vec::new(), step, seed_attempts, max_bodies };
        g.settle();
        g
    }

    /// The nodes a `Grow` or `RefitTest` step tests, in the order the body takes them.
    fn candidates(&self) -> Vec<u32> {
        match &self.step {
            Step::Grow(seed, _) => self.remaining.iter().copied().filter(|n| !seed.contains(n)).collect(),
            Step::RefitTest(body, _) => {
                let first = body.nodes[0];
                std::iter::once(first).chain(self.remaining.iter().copied().filter(|&n| n != first)).collect()
            }
            _ => Vec::new(),
        }
    }

    /// The step `answer` leads to.
    fn advance(&mut self, ctx: &Context, answer: Answer) {
        let candidates = self.candidates();
        self.step = match (std::mem::replace(&mut self.step, Step::Done), answer) {
            (Step::WholePool, Answer::Motion(Some(motion))) => {
                let nodes = std::mem::take(&mut self.remaining);
                self.finish(ctx, Body { nodes, motion })
            }
            (Step::WholePool, Answer::Motion(None)) => Step::Seed(0),
            (Step::Seed(a), Answer::Rigid(rigid)) => {
                // The paper's order: `i`, then `j` rigid with `i`, then `k` rigid with both.
                let i = self.remaining[a];
                let partners: Vec<u32> = self.remaining.iter().copied().filter(|&j| j != i).zip(rigid).filter_map(|(j, r)| r.then_some(j)).collect();
                let pairs: Vec<[u32; 2]> = partners
                    .iter()
                    .enumerate()
                    .flat_map(|(x, &j)| partners[x + 1..].iter().map(move |&k| [j, k]))
                    .filter(|&[j, k]| !collinear(ctx, i, j, k))
                    .collect();
                if pairs.is_empty() {
                    Step::Seed(a + 1)
                } else {
                    Step::Partners { a, i, pairs }
                }
            }
            (Step::Partners { a, i, pairs }, Answer::FirstPair(found)) => match found {
                Some(p) => Step::FitSeed(a, [i, pairs[p][0], pairs[p][1]]),
                None => Step::Seed(a + 1),
            },
            (Step::FitSeed(a, _), Answer::Motion(None)) => Step::Seed(a + 1),
            (Step::FitSeed(_, seed), Answer::Motion(Some(motion))) => Step::Grow(seed, motion),
            (Step::Grow(seed, motion), Answer::Fits(fits)) => {
                let mut fits = fits.into_iter();
                let members: Vec<u32> = std::iter::once(seed[0])
                    .chain(self.remaining.iter().copied().filter(|&n| n != seed[0] && (n == seed[1] || n == seed[2] || fits.next().expect("one answer per candidate"))))
                    .collect();
                let body = Body { nodes: members, motion };
                if body.nodes.len() <= 3 {
                    self.finish(ctx, body)
                } else {
                    Step::Refit(body)
                }
            }
            (Step::Refit(body), Answer::Motion(Some(motion))) => Step::RefitTest(body, motion),
            (Step::RefitTest(body, motion), Answer::Fits(fits)) => {
                // Keep the refit when it holds at least as many of the pool as before (the
                // members that still fit, plus any newcomers that now do).
                let members: Vec<u32> = candidates.into_iter().zip(fits).filter_map(|(n, ok)| ok.then_some(n)).collect();
                let keep = members.len() >= body.nodes.len() && members.first() == body.nodes.first();
                self.finish(ctx, if keep { Body { nodes: members, motion } } else { body })
            }
            _ => unreachable!("every step gets the answer to its own question"),
        };
        self.settle();
    }

    /// Takes a finished body out of the pool (its motion compact in low-memory encodes); the
    /// next step.
    fn finish(&mut self, ctx: &Context, mut body: Body) -> Step {
        if ctx.low_memory {
            body.motion.compact();
        }
        self.remaining.retain(|n| !body.nodes.contains(n));
        self.bodies.push(body);
        if self.bodies.len() >= self.max_bodies {
            Step::Done
        } else {
            Step::Seed(0)
        }
    }

    /// Ends a search that has no seed left to try.
    fn settle(&mut self) {
        if let Step::Seed(a) = self.step {
            if self.remaining.len() < 3 || a >= self.remaining.len().min(self.seed_attempts) {
                self.step = Step::Done;
            }
        }
    }
}

/// Advances all `growths` to the end, one round of batched questions at a time.
fn grow_all(ctx: &Context, backend: &dyn Backend, growths: &mut [Growth], on_progress: &dyn Fn(usize)) -> Result<(), EncodeError> {
    loop {
        on_progress(growths.iter().filter(|g| matches!(g.step, Step::Done)).count());
        let mut answers: Vec<(usize, Answer)> = Vec::new();
        {
            // One batch per kind of question.
            let (mut holding, mut fit, mut rigid, mut first_pair, mut fits) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for (k, g) in growths.iter().enumerate() {
                match &g.step {
                    Step::WholePool => holding.push((k, &g.remaining[..])),
                    Step::FitSeed(_, seed) => holding.push((k, &seed[..])),
                    Step::Refit(body) => fit.push((k, &body.nodes[..])),
                    Step::Seed(a) => {
                        let i = g.remaining[*a];
                        rigid.push((k, g.remaining.iter().filter(|&&j| j != i).map(|&j| [i, j]).collect::<Vec<_>>()));
                    }
                    Step::Partners { pairs, .. } => first_pair.push((k, &pairs[..])),
                    Step::Grow(_, motion) | Step::RefitTest(_, motion) => fits.push((k, motion.transforms(&ctx.transform_grid), g.candidates())),
                    Step::Done => {}
                }
            }
            if holding.is_empty() && fit.is_empty() && rigid.is_empty() && first_pair.is_empty() && fits.is_empty() {
                return Ok(());
            }
            if !holding.is_empty() {
                let bodies: Vec<&[u32]> = holding.iter().map(|&(_, b)| b).collect();
                let motions = backend.fit_holding(ctx, &bodies)?;
                answers.extend(holding.iter().map(|&(k, _)| k).zip(motions.into_iter().map(Answer::Motion)));
            }
            if !fit.is_empty() {
                let bodies: Vec<&[u32]> = fit.iter().map(|&(_, b)| b).collect();
                let motions = backend.fit(ctx, &bodies)?;
                answers.extend(fit.iter().map(|&(k, _)| k).zip(motions.into_iter().map(|m| Answer::Motion(Some(m)))));
            }
            if !rigid.is_empty() {
                let pairs: Vec<[u32; 2]> = rigid.iter().flat_map(|(_, p)| p.iter().copied()).collect();
                let mut answer = backend.pairs_rigid(ctx, &pairs)?.into_iter();
                answers.extend(rigid.iter().map(|(k, p)| (*k, Answer::Rigid(answer.by_ref().take(p.len()).collect()))));
            }
            if !first_pair.is_empty() {
                let lists: Vec<&[[u32; 2]]> = first_pair.iter().map(|&(_, l)| l).collect();
                let found = backend.first_rigid_pair(ctx, &lists)?;
                answers.extend(first_pair.iter().map(|&(k, _)| k).zip(found.into_iter().map(Answer::FirstPair)));
            }
            if !fits.is_empty() {
                let motions: Vec<Transforms> = fits.iter().map(|&(_, m, _)| m).collect();
                let tests: Vec<(u32, u32)> = fits.iter().enumerate().flat_map(|(m, (_, _, nodes))| nodes.iter().map(move |&n| (n, m as u32))).collect();
                let mut answer = backend.fits(ctx, &motions, &tests)?.into_iter();
                answers.extend(fits.iter().map(|(k, _, nodes)| (*k, Answer::Fits(answer.by_ref().take(nodes.len()).collect()))));
            }
        }
        for (k, answer) in answers {
            growths[k].advance(ctx, answer);
        }
    }
}

/// Three reference points whose triangle is too thin to pin a rotation.
fn collinear(ctx: &Context, i: u32, j: u32, k: u32) -> bool {
    let p = |n: u32| glam::Vec3::from_array(ctx.reference[n as usize]);
    let (a, b) = (p(j) - p(i), p(k) - p(i));
    a.cross(b).length() <= 1e-6 * a.length() * b.length()
}
