//! crb itself, through the encoder library: `--profile paper` (what Ma et al. 2014 store), the
//! default profile (quantised, entropy coded), and the default profile with no rigid bodies
//! (every node unassigned: the reference line that the default must never be larger than).
//!
//! In: the scene and ε. Out: the `.crb` file bytes and the encoder's report (RB, CRB and UN
//! counts, seconds per stage, live CRBs per frame). Decoding goes through the real decoder
//! crate (`crb_decoder::CrbFile`), frame by frame, as a player would.

use anyhow::{bail, Result};
use crb_decoder::CrbFile;
use crb_encoder::scene::Scene;
use crb_encoder::{Decomposition, EncodeOptions, Profile};

use super::{Budget, Encoded, Method, MethodInfo, Shape};

/// crb with one profile and decomposition.
pub struct Crb {
    profile: Profile,
    decomposition: Decomposition,
    name: &'static str,
}

impl Crb {
    /// `--profile paper`.
    pub fn paper() -> Crb {
        Crb { profile: Profile::Paper, decomposition: Decomposition::RigidBodies, name: crate::report::CRB_PAPER }
    }
    /// The default profile.
    pub fn default_profile() -> Crb {
        Crb { profile: Profile::Default, decomposition: Decomposition::default(), name: crate::report::CRB_DEFAULT }
    }
    /// The default profile with every node unassigned.
    pub fn no_rigid_bodies() -> Crb {
        Crb { profile: Profile::Default, decomposition: Decomposition::Unassigned, name: crate::report::CRB_NO_RBS }
    }
}

impl Method for Crb {
    fn name(&self) -> &str {
        self.name
    }

    fn encode(&self, scene: &Scene, eps: f64, _budget: &Budget) -> Result<Encoded> {
        let out = crb_encoder::encode(scene, &EncodeOptions { eps, profile: self.profile, decomposition: self.decomposition, ..Default::default() })?;
        let r = out.report;
        let info = MethodInfo {
            rbs: Some(r.rbs),
            crbs: Some(r.crbs),
            uns: Some(r.uns),
            stage_seconds: r.stage_seconds.iter().map(|(s, t)| (s.to_string(), *t)).collect(),
            live_crbs_per_frame: r.live_crbs_per_frame,
            ..Default::default()
        };
        Ok(Encoded { bytes: out.bytes, info })
    }

    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let file = CrbFile::parse(bytes)?;
        let h = file.header();
        if h.frames as usize != shape.frames || h.nodes as usize != shape.nodes {
            bail!("file holds {} frames × {} nodes, expected {} × {}", h.frames, h.nodes, shape.frames, shape.nodes);
        }
        let per = shape.nodes * 3;
        let mut out = vec![0f32; shape.len()];
        for f in 0..shape.frames {
            file.frame_into(f as u32, &mut out[f * per..(f + 1) * per])?;
        }
        Ok(out)
    }
}
