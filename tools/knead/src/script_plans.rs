//! `knead script-plans --scene FILE`: a scripted stand-in for the planner (knead-planner is
//! the real one), for exercising the chain without C3+ — for each estimate it publishes a
//! plan whose knots follow the scene's `[script]` (positions and velocities of the scripted
//! EE path, 12 knots 50 ms apart, from the estimate's scene time). It exercises the whole process set (estimate → plan → bridge → sim) with the
//! planner's cadence and header chain, and says `plan_status::SOLVED` with zero cost and no
//! iterations: it solves nothing.

use std::path::PathBuf;

use knead_blocks::{
    DeformableState, Plan, RobotState,
    plan::{plan_phase, plan_status},
};
use knead_bus::{BusNode, Flow, WaitLoop, Wake};

use crate::CliError;

/// Knots per plan and their spacing.
const KNOTS: usize = 12;
const KNOT_DT_NS: i64 = 50_000_000;

/// `knead script-plans` arguments.
#[derive(clap::Args, Debug)]
pub struct ScriptPlansArgs {
    /// Scene file with a [script] section.
    #[arg(long)]
    scene: PathBuf,
}

pub fn run(args: ScriptPlansArgs) -> Result<(), CliError> {
    let scene = knead_model::load_scene(&args.scene).map_err(|e| CliError::input(e.to_string()))?;
    let script = scene.spec.script.clone().ok_or_else(|| {
        CliError::input(format!(
            "{}: script: `knead script-plans` needs a [script] section",
            args.scene.display()
        ))
    })?;
    let e = |e: knead_bus::OpenError| CliError::input(e.to_string());
    let node = BusNode::create("knead-script-plans").map_err(|e| CliError::input(e.to_string()))?;
    let estimates = node.subscriber::<DeformableState>().create().map_err(e)?;
    let states = node.subscriber::<RobotState>().create().map_err(e)?;
    let mut plans = node.publisher::<Plan>().create().map_err(e)?;
    let k = script.stiffness;
    eprintln!("knead script-plans: ready (a scripted stand-in for the planner)");
    let mut last_state: Option<(knead_blocks::Header, u64)> = None;
    let mut failure = None;
    let mut rejected = 0u64;
    let mut wait = WaitLoop::new();
    let id = wait.attach(&estimates);
    wait.run(|wake| {
        if let Ok(Some(s)) = states.latest() {
            last_state = Some((s.header, s.recv_ns));
        }
        if wake != Wake::Data(id) {
            return Flow::Continue;
        }
        let Ok(Some(est)) = estimates.latest() else {
            return Flow::Continue;
        };
        // A bad or flagged estimate gets no plan (the bridge then holds on a stale plan).
        if knead_blocks::Block::validate(&*est).is_err()
            || est.flags
                & (knead_blocks::perception::deformable_flags::TOO_FEW_POINTS
                    | knead_blocks::perception::deformable_flags::UNMASKED
                    | knead_blocks::perception::deformable_flags::STALE_INPUT)
                != 0
        {
            rejected += 1;
            return Flow::Continue;
        }
        let t = est.header.scene_time_ns;
        let result = plans.publish(|p| {
            p.header.scene_time_ns = t;
            p.header.origin_stamp_ns = est.header.origin_stamp_ns;
            p.header.set_input(0, &est.header, est.recv_ns);
            if let Some((h, recv)) = &last_state {
                p.header.set_input(1, h, *recv);
            }
            p.first_knot_time_ns = t;
            p.knot_dt_ns = KNOT_DT_NS;
            p.knot_count = KNOTS as u64;
            for j in 0..KNOTS {
                let (pos, vel) = script.target((t + j as i64 * KNOT_DT_NS) as f64 * 1e-9);
                p.ee_position[3 * j..3 * j + 3].copy_from_slice(&pos);
                p.ee_velocity[3 * j..3 * j + 3].copy_from_slice(&vel);
            }
            p.stiffness = [k, k, k, 0.0, 0.0, 0.0];
            p.status = plan_status::SOLVED;
            p.phase = plan_phase::ACT;
        });
        if let Err(err) = result {
            failure = Some(err.to_string());
            return Flow::Stop;
        }
        Flow::Continue
    })
    .map_err(|e| CliError::input(e.to_string()))?;
    eprintln!("knead script-plans: {rejected} estimates rejected (invalid or too few points)");
    match failure {
        Some(f) => Err(CliError::input(f)),
        None => Ok(()),
    }
}
