//! The encoder's model of a scene as the stages build it: rigid bodies, the tree of composite
//! rigid bodies, and the plans of the unassigned nodes. The stages pass these between each
//! other (and `file_writer` writes them), so they live here, below every stage, rather than in
//! the stage that first makes them.

use crate::rigid_fit::Motion;

/// A rigid body: its nodes and its motion (built by `srb_construction`, merged by
/// `srb_combination` and `un_compression1`).
#[derive(Clone, Debug)]
pub struct Body {
    /// Node indices; the first is the representative node.
    pub nodes: Vec<u32>,
    /// Transforms per frame.
    pub motion: Motion,
}

/// One composite rigid body (`crb_generation`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CrbNode {
    /// The CRB it was divided from.
    pub parent: Option<u32>,
    /// First live frame.
    pub ts: u32,
    /// Last live frame.
    pub te: u32,
    /// Its RBs, the seed first.
    pub rbs: Vec<u32>,
    /// The RB whose transforms the CRB uses.
    pub seed: u32,
}

/// The CRB tree, in creation order (so ordered by start frame, parents before children).
#[derive(Clone, Debug, Default)]
pub struct CrbTree {
    /// All CRBs.
    pub crbs: Vec<CrbNode>,
    /// Children of each CRB.
    pub children: Vec<Vec<u32>>,
}

impl CrbTree {
    /// Number of CRBs live at each frame (the paper's Figure 14).
    pub fn live_per_frame(&self, frames: usize) -> Vec<u32> {
        let mut live = vec![0u32; frames];
        for c in &self.crbs {
            for f in c.ts..=c.te {
                live[f as usize] += 1;
            }
        }
        live
    }
}

/// Where an unassigned node follows the tree and where its stored positions begin
/// (`un_compression2`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnPlan {
    /// Node index.
    pub node: u32,
    /// CRBs followed, root first.
    pub path: Vec<u32>,
    /// Frames `0..rigid_end` follow the path; positions are stored from `rigid_end` on.
    pub rigid_end: u32,
}
