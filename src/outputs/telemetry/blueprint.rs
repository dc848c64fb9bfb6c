//! The viewer layout every vgyro recording carries, so the viewer opens on it:
//!
//! ```text
//! +-------------------------------+---------------------------+
//! | Virtual gyro (rates, deg/s)   | Attitude (3D body model)  |
//! +-------------------------------+---------------------------+
//! | Raw gyros (deg/s)             | Allan deviation (log-log) |
//! +-------------------------------+---------------------------+
//! | Attitude, bias (tabs)         | Noise | Health | Events   |
//! +-------------------------------+---------------------------+
//! ```
//!
//! Views are rooted at source 0's entities (see [`super::entities`]); other sources'
//! entities appear in the blueprint panel and can be dragged in.

use super::entities as ent;
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

fn series(name: &str, contents: &[&str]) -> ContainerLike {
    TimeSeriesView::new(name)
        .with_contents(contents.iter().map(|c| c.to_string()))
        .into()
}

/// The blueprint (auto views off: exactly these panels).
pub fn blueprint() -> Blueprint {
    let left = Vertical::new([
        series(
            "Virtual gyro (deg/s)",
            &[
                &format!("+ {}", ent::KALMAN),
                &format!("+ {}", ent::AVERAGE),
                &format!("+ {}", ent::OLC),
                &format!("+ {}", ent::CORRECTED),
            ],
        ),
        series("Raw gyros (deg/s)", &["+ /rates/gyro/**"]),
        Tabs::new([
            series("Roll, pitch, yaw (deg)", &[&format!("+ {}", ent::RPY)]),
            series(
                "Bias (deg/h)",
                &[&format!("+ {}", ent::BIAS), &format!("+ {}", ent::BIAS_STD)],
            ),
            series(
                "Sigmas",
                &[
                    &format!("+ {}", ent::KALMAN_STD),
                    &format!("+ {}", ent::RPY_STD),
                ],
            ),
            series(
                "Aiding",
                &["+ /sensors/**", &format!("+ {}", ent::REJECTED)],
            ),
        ])
        .into(),
    ]);
    let right = Vertical::new([
        Spatial3DView::new("Attitude")
            .with_origin("/world")
            .with_contents(["+ /world/**"])
            .into(),
        Spatial2DView::new("Allan deviation (log-log, grid labelled)")
            .with_origin("/allan")
            .with_contents(["+ /allan/**"])
            .into(),
        Tabs::new([
            TextDocumentView::new("Noise model")
                .with_contents([format!("+ {}", ent::NOISE_TABLE)])
                .into(),
            series(
                "Noise estimates",
                &["+ /noise/**", &format!("- {}", ent::NOISE_TABLE)],
            ),
            series("Health", &["+ /health/**"]),
            TextLogView::new("Events")
                .with_contents(["+ /events/**"])
                .into(),
        ])
        .into(),
    ])
    .with_row_shares([1.0, 1.3, 1.0]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]))
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        // Board time (the host time of a fast replay spans a fraction of a second),
        // following the latest data, as a live display should.
        .with_time_panel(
            TimePanel::new()
                .with_timeline("board_time")
                .with_play_state(PlayState::Following),
        )
}
