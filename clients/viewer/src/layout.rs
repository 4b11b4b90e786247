//! The viewer's layout (a Rerun blueprint): the 3-D world large, rallyd's timing and the
//! episodes beside it, the side panels folded away. The user may rearrange it; this is
//! only the default.

use crate::rerun;
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial3DView,
    TextLogView, TimeSeriesView, Vertical,
};

pub fn send(rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
    let side = Vertical::new([
        TimeSeriesView::new("commit and lateness, µs")
            .with_origin("/metrics")
            .with_contents(["+ $origin/commit_max_us", "+ $origin/jitter_max_us"])
            .into(),
        TimeSeriesView::new("faults")
            .with_origin("/metrics/faults")
            .into(),
        TimeSeriesView::new("policy version")
            .with_origin("/metrics/policy_version")
            .into(),
        TextLogView::new("episodes").with_origin("/episodes").into(),
    ]);
    let root = Horizontal::new([
        Spatial3DView::new("world").with_origin("/world").into(),
        side.into(),
    ])
    .with_column_shares([3.0, 1.0]);
    Blueprint::new(root)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .send(rec, BlueprintActivation::default())
}
