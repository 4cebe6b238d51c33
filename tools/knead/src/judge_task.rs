//! The judge's task from a scene's `[task]`.

use knead_judge::JudgeTask;
use knead_model::{Scene, scene_task::TaskKind};

/// What the judge checks for `scene` (None without a `[task]`).
pub fn judge_task(scene: &Scene) -> Option<JudgeTask> {
    let task = scene.task.as_ref()?;
    Some(match task.kind {
        TaskKind::Flatten => JudgeTask::Flatten {
            target: task.target_height - scene.world.table_height,
            tolerance: task.tolerance,
            table: scene.world.table_height,
        },
        TaskKind::Push => JudgeTask::Push {
            target: task.target,
            tolerance: task.tolerance,
        },
    })
}
