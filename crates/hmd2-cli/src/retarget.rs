//! `hmd2 retarget`: a body motion (BVH, MVNX, Nymeria npz) mapped onto another skeleton
//! ([`hmd2_core::retarget`], docs/design.md §4.1), written as BVH.

use std::path::PathBuf;

use anyhow::Context;
use hmd2_core::retarget::{Reference, Retargeter};

#[derive(clap::Args)]
pub struct RetargetArgs {
    /// The motion to retarget (`.bvh[.gz]`, `.mvnx`, Nymeria `xdata.npz`).
    motion: PathBuf,
    /// A BVH whose skeleton the motion is mapped onto (e.g. a Bandai-Namco clip for the shipped
    /// models' skeleton). A static placeholder root is dropped.
    #[arg(long)]
    onto: PathBuf,
    /// Output BVH (cm, Y up).
    #[arg(long)]
    out: PathBuf,
    /// Reference frame of the source motion: a frame where the body stands the same way as in
    /// `--onto-frame`. Without both, the two rest poses are taken to be the same posture (e.g. two
    /// T-poses).
    #[arg(long, requires = "onto_frame")]
    source_frame: Option<usize>,
    /// Reference frame of the `--onto` file.
    #[arg(long, requires = "source_frame")]
    onto_frame: Option<usize>,
    /// Keep the target skeleton's own bone offsets instead of the source subject's body (joint
    /// positions then differ from the source's where bone lengths do).
    #[arg(long)]
    keep_target_proportions: bool,
    /// Replace `--out` if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(args: &RetargetArgs) -> anyhow::Result<()> {
    hmd2_core::io::output::check_output(&args.out, &[&args.motion, &args.onto], args.force)?;
    let source = hmd2_core::io::read_body(&args.motion)?;
    let onto = hmd2_core::io::bvh::read_bvh_motion(&args.onto, &hmd2_core::io::bvh::BvhOptions::default())?;
    let onto = onto.drop_static_root()?.unwrap_or(onto);
    let frame = |m: &hmd2_core::Motion, f: usize, what: &str| -> anyhow::Result<Vec<hmd2_core::glam::Quat>> {
        anyhow::ensure!(
            f < m.frames(),
            "{what} {f} is past the last frame {} of the file",
            m.frames().saturating_sub(1)
        );
        Ok(m.frame_rotations(f).to_vec())
    };
    let (src_ref, onto_ref) = match (args.source_frame, args.onto_frame) {
        (Some(a), Some(b)) => (Some(frame(&source, a, "--source-frame")?), Some(frame(&onto, b, "--onto-frame")?)),
        _ => (None, None),
    };
    let reference = match (&src_ref, &onto_ref) {
        (Some(a), Some(b)) => Reference::Poses { source: a, target: b },
        _ => Reference::RestPose,
    };
    let retargeter = Retargeter::new(&source.skeleton, &onto.skeleton, reference)
        .with_context(|| format!("matching {} onto {}", args.motion.display(), args.onto.display()))?;
    let out = if args.keep_target_proportions {
        retargeter.retarget_with_offsets(&source, onto.skeleton.rest_offsets())?
    } else {
        retargeter.retarget(&source)?
    };
    let matched = retargeter.joint_map().iter().filter(|m| m.is_some()).count();
    hmd2_core::io::bvh::write_bvh(&args.out, &out, &hmd2_core::io::bvh::BvhWriteOptions::default())?;
    println!(
        "{} frames of `{}` onto `{}` ({matched} of {} joints matched) → {}",
        out.frames(),
        source.skeleton.name,
        onto.skeleton.name,
        onto.skeleton.len(),
        args.out.display()
    );
    Ok(())
}
