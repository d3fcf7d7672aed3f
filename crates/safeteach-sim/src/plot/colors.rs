//! The colours of the figures and plots.

use plotters::style::RGBColor;

/// The guided path ρ(t).
pub(crate) const C_GUIDED: RGBColor = RGBColor(31, 119, 180);
/// The unperturbed path ρ_un(t).
pub(crate) const C_UNPERTURBED: RGBColor = RGBColor(230, 115, 0);
/// The D_s sphere and the boundary h = 0.
pub(crate) const C_SPHERE: RGBColor = RGBColor(200, 30, 30);
/// Intervals in which the safety constraint is active.
pub(crate) const C_ACTIVE: RGBColor = RGBColor(255, 190, 40);
/// Shadows on the floor of Fig. 2.
pub(crate) const C_SHADOW: RGBColor = RGBColor(150, 150, 150);
/// x, y, z components.
pub(crate) const C_AXES: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];
/// Commanded joint torques.
pub(crate) const C_TAU: RGBColor = RGBColor(31, 119, 180);
/// Unmodified joint torques.
pub(crate) const C_TAU_UN: RGBColor = RGBColor(60, 60, 60);
/// Line colours for obstacle i (cycled).
pub(crate) const C_OBSTACLES: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
/// One colour per dynamics form in the sweep plots (cycled).
pub(crate) const C_FORMS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];
/// The violation threshold in the sweep plots.
pub(crate) const C_THRESHOLD: RGBColor = RGBColor(200, 30, 30);
