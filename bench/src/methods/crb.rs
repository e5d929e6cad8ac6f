//! crb itself, through the encoder library: `--profile paper` (what Ma et al. 2014 store) and
//! the default profile (quantised, delta coded, deflated).
//!
//! In: the scene and ε. Out: the `.crb` file bytes and the encoder's report (RB, CRB and UN
//! counts, seconds per stage, live CRBs per frame). Decoding goes through the real decoder
//! crate (`crb_decoder::CrbFile`), frame by frame, as a player would.

use anyhow::{bail, Result};
use crb_decoder::CrbFile;
use crb_encoder::scene::Scene;
use crb_encoder::{EncodeOptions, Profile};

use super::{Budget, Encoded, Method, MethodInfo, Shape};

/// crb with one profile.
pub struct Crb {
    profile: Profile,
    name: &'static str,
}

impl Crb {
    /// `--profile paper`.
    pub fn paper() -> Crb {
        Crb { profile: Profile::Paper, name: crate::report::CRB_PAPER }
    }
    /// The default profile.
    pub fn default_profile() -> Crb {
        Crb { profile: Profile::Default, name: crate::report::CRB_DEFAULT }
    }
}

impl Method for Crb {
    fn name(&self) -> &str {
        self.name
    }

    fn encode(&self, scene: &Scene, eps: f64, _budget: &Budget) -> Result<Encoded> {
        let out = crb_encoder::encode(scene, &EncodeOptions { eps, profile: self.profile, ..Default::default() })?;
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
