//! Fig. 2: the 3D path ρ(t) and the unperturbed ρ_un(t) with the D_s sphere of each obstacle as a
//! wireframe, the x–y and x–z projections (equal aspect) and the distance ‖ρ − ρ_o‖ − D_s over time.

use super::outline::{hull, outline};
use super::prepared::{drawn, gap, obstacle_at, obstacle_points, path_frame, Prepared};
use crate::plot::axes::{decimals_for, grid, range_with_margin, tick};
use crate::plot::colors::{C_GUIDED, C_OBSTACLES, C_SHADOW, C_SPHERE, C_UNPERTURBED};
use crate::plot::decimate::{thin_pixels, thin_points};
use crate::plot::font::{
    text_style, DESC_PX, LEGEND_PX, NOTE_PX, PANEL_TITLE_PX, TICK_PX, TITLE_PX,
};
use crate::plot::legend::{dashed, dashed_legend, legend_row, solid_legend, Glyph};
use crate::plot::render::Plot;
use crate::plot::time::TimePanel;
use crate::plot::DrawResult;
use plotters::coord::ranged3d::ProjectionMatrix;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use safeteach::Obstacle;

/// File stem of Fig. 2.
pub(super) const STEM: &str = "fig2_path";

/// Fig. 2 of the prepared data.
pub(super) struct Fig2<'a>(pub(super) &'a Prepared<'a>);

/// Robot base frame (x, y, z; z up) to plotters' 3D frame (X right, Y up, Z towards the viewer before
/// the view rotation): X = x, Y = z, Z = −y keeps the frame right-handed, so the picture is not mirrored.
fn to_plot3(r: &[f64; 3]) -> (f64, f64, f64) {
    (r[0], r[2], -r[1])
}

/// Points of a circle of radius `r` around `(cx, cy)`.
fn circle2(cx: f64, cy: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// Wireframe rings of a sphere in robot coordinates: latitude circles and meridians.
fn sphere_wireframe(c: &[f64; 3], r: f64) -> Vec<Vec<[f64; 3]>> {
    use std::f64::consts::{PI, TAU};
    let mut rings = Vec::new();
    let seg = 48;
    for k in 1..8 {
        let polar = PI * k as f64 / 8.0;
        let (z, rr) = (r * polar.cos(), r * polar.sin());
        rings.push(
            (0..=seg)
                .map(|s| {
                    let a = TAU * s as f64 / seg as f64;
                    [c[0] + rr * a.cos(), c[1] + rr * a.sin(), c[2] + z]
                })
                .collect(),
        );
    }
    for m in 0..8 {
        let az = PI * m as f64 / 8.0;
        rings.push(
            (0..=seg)
                .map(|s| {
                    let a = TAU * s as f64 / seg as f64;
                    [
                        c[0] + r * a.sin() * az.cos(),
                        c[1] + r * a.sin() * az.sin(),
                        c[2] + r * a.cos(),
                    ]
                })
                .collect(),
        );
    }
    rings
}

impl Plot for Fig2<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.0;
        let area = root.titled(
            if p.spheres_only {
                "Fig. 2 — path ρ(t) of the end-effector, unperturbed path ρ_un(t), and the D_s sphere"
            } else {
                "Fig. 2 — path ρ(t) of the end-effector, unperturbed path ρ_un(t), and the obstacles"
            },
            text_style(TITLE_PX),
        )?;
        let (w, _) = area.dim_in_pixel();
        let (left, right) = area.split_horizontally(w * 55 / 100);
        draw_path_3d(&left, p)?;
        let panels = right.split_evenly((3, 1));
        draw_projection(&panels[0], p, 1, "x–y projection (top view)")?;
        draw_projection(&panels[1], p, 2, "x–z projection (side view)")?;
        draw_gap(&panels[2], p)?;
        Ok(())
    }
}

/// Projects robot-frame points to pixels of a 3D chart in floating point. Plotters' own 3D coordinate
/// rounds every axis to whole "3D pixels" before projecting, which makes dense, slanted paths zigzag;
/// here only the final 2D pixel is rounded.
struct Projector {
    m: ProjectionMatrix,
    lo: [f64; 3],
    span: [f64; 3],
    size: f64,
    base: (i32, i32),
}

impl Projector {
    /// Pixel (relative to the plotting area) of a robot-frame point.
    fn px(&self, r: &[f64; 3]) -> (i32, i32) {
        let q = to_plot3(r);
        let v = [q.0, q.1, q.2];
        let c: Vec<f64> = (0..3)
            .map(|k| (v[k] - self.lo[k]) / self.span[k] * self.size)
            .collect();
        let m = self.m.as_ref();
        let x = c[0] * m[0][0] + c[1] * m[0][1] + c[2] * m[0][2] + m[0][3];
        let y = c[0] * m[1][0] + c[1] * m[1][1] + c[2] * m[1][2] + m[1][3];
        (
            x.round() as i32 - self.base.0,
            y.round() as i32 - self.base.1,
        )
    }

    /// Pixels of a polyline, thinned so that consecutive vertices are at least 3 px apart (wide
    /// lines made of sub-pixel segments look serrated); the last vertex is always kept.
    fn path(&self, pts: impl IntoIterator<Item = [f64; 3]>) -> Vec<(i32, i32)> {
        thin_pixels(pts.into_iter().map(|r| self.px(&r)), 3)
    }
}

fn draw_path_3d<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Prepared) -> DrawResult<DB> {
    let d = p.d;
    // Equal spans on every axis, so that the sphere looks like a sphere.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut take = |q: &[f64; 3]| {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    };
    for &i in &p.path_idx {
        take(&d.rho[i]);
        take(&d.rho_un[i]);
    }
    for q in obstacle_points(d) {
        take(&q);
    }
    let span = (0..3).map(|k| hi[k] - lo[k]).fold(1e-3, f64::max) * 1.08;
    let mid: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let r = |k: usize| (mid[k] - span / 2.0)..(mid[k] + span / 2.0);
    let (xr, yr, zr) = (r(0), r(1), r(2));
    let floor = zr.start; // robot z of the floor plane, where the shadows go
    let dec = decimals_for(span);

    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .margin_top(30)
        .build_cartesian_3d(xr.clone(), zr.clone(), (-yr.end)..(-yr.start))?;
    // Fix the cube's pixel size (plotters' default: 4/5 of the smaller side) so that `Projector`
    // knows it, then set the view.
    let (pxr, pyr) = chart.plotting_area().get_pixel_range();
    let size = ((pxr.end - pxr.start).min(pyr.end - pyr.start) * 4 / 5).max(10);
    chart.set_3d_pixel_range((size, size, size));
    chart.with_projection(|mut pb| {
        pb.yaw = 0.65;
        pb.pitch = 0.38;
        pb.scale = 0.78;
        pb.into_matrix()
    });
    let fx = move |v: &f64| tick(*v, dec);
    let fz = move |v: &f64| tick(-*v, dec);
    chart
        .configure_axes()
        .label_style(text_style(TICK_PX))
        .x_labels(5)
        .y_labels(5)
        .z_labels(5)
        .max_light_lines(1)
        .light_grid_style(BLACK.mix(0.05))
        .bold_grid_style(BLACK.mix(0.15))
        .axis_panel_style(RGBColor(235, 240, 248).mix(0.6))
        .x_formatter(&fx)
        .y_formatter(&fx)
        .z_formatter(&fz)
        .draw()?;

    // Axis names, placed past the end of each axis' tick labels.
    let desc = text_style(DESC_PX);
    let gap = span * 0.16;
    chart.draw_series([
        Text::new("x (m)", (mid[0], zr.start, -yr.start + gap), desc.clone()),
        Text::new("y (m)", (xr.end + gap, zr.start, -mid[1]), desc.clone()),
        Text::new(
            "z (m)",
            (xr.start, zr.end + gap * 0.25, -yr.start),
            desc.clone(),
        ),
    ])?;

    let pa = chart.plotting_area().strip_coord_spec();
    let pr = Projector {
        m: *chart.as_coord_spec().projection(),
        lo: [xr.start, zr.start, -yr.end],
        span: [span; 3],
        size: size as f64,
        base: pa.get_base_pixel(),
    };
    let idx = &p.path_idx;

    // Shadows on the floor plane (robot z = lower end of the z range) give a sense of depth.
    let (mid, half) = path_frame(d);
    for o in &drawn(d) {
        let ring: Vec<[f64; 3]> = match o {
            Obstacle::Sphere(s) => circle2(s.center[0], s.center[1], s.safety_distance, 64)
                .into_iter()
                .map(|(x, y)| [x, y, floor])
                .collect(),
            // A plane's shadow would cover the floor: none.
            Obstacle::Plane(_) => continue,
            other => hull(
                outline(other, &mid, half)
                    .into_iter()
                    .flatten()
                    .map(|q| (q[0], q[1]))
                    .collect(),
            )
            .into_iter()
            .map(|(x, y)| [x, y, floor])
            .collect(),
        };
        pa.draw(&Polygon::new(pr.path(ring), C_SPHERE.mix(0.15).filled()))?;
    }
    let shadow = |path: &[[f64; 3]]| pr.path(idx.iter().map(|&i| [path[i][0], path[i][1], floor]));
    pa.draw(&PathElement::new(
        shadow(&d.rho_un),
        C_SHADOW.mix(0.45).stroke_width(1),
    ))?;
    pa.draw(&PathElement::new(
        shadow(&d.rho),
        C_SHADOW.mix(0.7).stroke_width(2),
    ))?;

    // Obstacles as wireframes.
    for o in &drawn(d) {
        let rings = match o {
            Obstacle::Sphere(s) => sphere_wireframe(&s.center, s.safety_distance),
            other => outline(other, &mid, half),
        };
        for ring in rings {
            pa.draw(&PathElement::new(
                pr.path(ring),
                C_SPHERE.mix(0.55).stroke_width(1),
            ))?;
        }
    }

    // Paths, start, closest approach with a drop line to the floor.
    let path = |path: &[[f64; 3]]| pr.path(idx.iter().map(|&i| path[i]));
    pa.draw(&plotters::element::DashedPathElement::new(
        path(&d.rho_un),
        8,
        6,
        C_UNPERTURBED.stroke_width(2),
    ))?;
    pa.draw(&PathElement::new(path(&d.rho), C_GUIDED.stroke_width(3)))?;
    pa.draw(&Circle::new(pr.px(&d.rho[0]), 6, C_GUIDED.filled()))?;
    let (i, c) = p.overall_closest();
    let q = d.rho[c.index];
    pa.draw(&PathElement::new(
        vec![pr.px(&q), pr.px(&[q[0], q[1], floor])],
        BLACK.mix(0.5),
    ))?;
    pa.draw(&Circle::new(pr.px(&q), 7, BLACK.stroke_width(3)))?;

    // Legend: empty series carry the labels of what was drawn above.
    type Empty3 = std::iter::Empty<PathElement<(f64, f64, f64)>>;
    let none = || Empty3::default();
    chart
        .draw_series(none())?
        .label("ρ(t) guided")
        .legend(solid_legend!(C_GUIDED, 3));
    chart
        .draw_series(none())?
        .label("ρ_un(t) unperturbed")
        .legend(dashed_legend!(C_UNPERTURBED, 2));
    chart
        .draw_series(none())?
        .label(if p.spheres_only {
            "D_s sphere (floor: its shadow)"
        } else {
            "obstacles (floor: their shadows)"
        })
        .legend(solid_legend!(C_SPHERE, 2));
    chart
        .draw_series(none())?
        .label("start")
        .legend(|(x, y)| Circle::new((x + 12, y), 6, C_GUIDED.filled()));
    chart
        .draw_series(none())?
        .label(format!(
            "closest approach ({})",
            fmt_gap(c.gap, &d.obstacles[i])
        ))
        .legend(|(x, y)| Circle::new((x + 12, y), 6, BLACK.stroke_width(3)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .margin(8)
        .label_font(text_style(LEGEND_PX))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .draw()?;
    Ok(())
}

/// "3.2 mm outside" / "1.0 mm inside" the sphere (or the box, …).
fn fmt_gap(gap: f64, o: &Obstacle) -> String {
    let mm = gap * 1e3;
    let what = o.shape_name();
    if mm >= 0.0 {
        format!("{mm:.1} mm outside the {what}")
    } else {
        format!("{:.1} mm inside the {what}", -mm)
    }
}

/// x–y (`axis = 1`) or x–z (`axis = 2`) projection with equal aspect ratio.
fn draw_projection<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    p: &Prepared,
    axis: usize,
    title: &str,
) -> DrawResult<DB> {
    let d = p.d;
    let area = panel.titled(title, text_style(PANEL_TITLE_PX))?;
    let (margin, margin_right, xl, yl) = (8u32, 24u32, 40u32, 70u32);
    let (w, h) = area.dim_in_pixel();
    let pw = w.saturating_sub(margin + margin_right + yl).max(10) as f64;
    let ph = h.saturating_sub(2 * margin + xl).max(10) as f64;

    let xs = p
        .path_idx
        .iter()
        .flat_map(|&i| [d.rho[i][0], d.rho_un[i][0]]);
    let ys = p
        .path_idx
        .iter()
        .flat_map(|&i| [d.rho[i][axis], d.rho_un[i][axis]]);
    let opts = obstacle_points(d);
    let ox = opts.iter().map(|q| q[0]);
    let oy = opts.iter().map(|q| q[axis]);
    let (x0, x1) = range_with_margin(xs.chain(ox), 0.04);
    let (y0, y1) = range_with_margin(ys.chain(oy), 0.06);
    // Same metres per pixel on both axes: widen the range that is too narrow.
    let s = ((x1 - x0) / pw).max((y1 - y0) / ph);
    let (xc, yc) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (xr, yr) = (
        (xc - s * pw / 2.0)..(xc + s * pw / 2.0),
        (yc - s * ph / 2.0)..(yc + s * ph / 2.0),
    );
    let (dx, dy) = (
        decimals_for(xr.end - xr.start),
        decimals_for(yr.end - yr.start),
    );

    let mut chart = ChartBuilder::on(&area)
        .margin(margin)
        .margin_right(margin_right)
        .x_label_area_size(xl)
        .y_label_area_size(yl)
        .build_cartesian_2d(xr, yr)?;
    let names = ["x (m)", "y (m)", "z (m)"];
    grid(
        chart
            .configure_mesh()
            .x_desc(names[0])
            .y_desc(names[axis])
            .axis_desc_style(text_style(DESC_PX))
            .label_style(text_style(TICK_PX))
            .x_labels(6)
            .y_labels(4)
            .x_label_formatter(&|v| tick(*v, dx))
            .y_label_formatter(&|v| tick(*v, dy)),
    )
    .draw()?;

    let (mid, half) = path_frame(d);
    for o in &drawn(d) {
        let ring = match o {
            Obstacle::Sphere(sp) => circle2(sp.center[0], sp.center[axis], sp.safety_distance, 96),
            // A plane seen face-on would cover the view: only planes seen edge-on are drawn.
            Obstacle::Plane(pl)
                if {
                    let n = nalgebra::Vector3::from(pl.normal).normalize();
                    n[3 - axis].abs() > 0.7
                } =>
            {
                continue
            }
            other => hull(
                outline(other, &mid, half)
                    .into_iter()
                    .flatten()
                    .map(|q| (q[0], q[axis]))
                    .collect(),
            ),
        };
        chart.draw_series(std::iter::once(Polygon::new(
            ring.clone(),
            C_SPHERE.mix(0.12).filled(),
        )))?;
        chart.draw_series(LineSeries::new(ring, C_SPHERE.stroke_width(2)))?;
    }
    let pts = |path: &[[f64; 3]]| -> Vec<(f64, f64)> {
        let v = p
            .path_idx
            .iter()
            .map(|&i| (path[i][0], path[i][axis]))
            .collect();
        thin_points(v, 3.0 * s)
    };
    chart.draw_series(dashed(pts(&d.rho_un), C_UNPERTURBED, 2))?;
    chart.draw_series(LineSeries::new(pts(&d.rho), C_GUIDED.stroke_width(2)))?;
    chart.draw_series(std::iter::once(Circle::new(
        (d.rho[0][0], d.rho[0][axis]),
        5,
        C_GUIDED.filled(),
    )))?;
    let (_, c) = p.overall_closest();
    let q = d.rho[c.index];
    chart.draw_series(std::iter::once(Circle::new(
        (q[0], q[axis]),
        6,
        BLACK.stroke_width(2),
    )))?;
    Ok(())
}

/// Distance to each sphere's surface over time, ‖ρ − ρ_o‖ − D_s in mm, guided and unperturbed.
fn draw_gap<DB: DrawingBackend>(panel: &DrawingArea<DB, Shift>, p: &Prepared) -> DrawResult<DB> {
    let d = p.d;
    let area = panel.titled(
        if p.spheres_only {
            "distance to the sphere surface ‖ρ − ρ_o‖ − D_s"
        } else {
            "signed distance to each obstacle (spheres: ‖ρ − ρ_o‖ − D_s)"
        },
        text_style(PANEL_TITLE_PX),
    )?;
    let multi = d.obstacles.len() > 1;
    let (i, c) = p.overall_closest();
    let tq = d.t[c.index];
    let which = if multi {
        format!(" (obstacle {})", i)
    } else {
        String::new()
    };
    let un_min = p
        .closest_un
        .iter()
        .map(|c| c.gap)
        .fold(f64::INFINITY, f64::min);
    let (note_area, plot) = area.split_vertically(22);
    let (nw, nh) = note_area.dim_in_pixel();
    note_area.draw(&Text::new(
        format!(
            "closest{which}: {:.1} mm at t = {:.3} s   (unperturbed path: {:.1} mm)",
            c.gap * 1e3,
            tq,
            un_min * 1e3
        ),
        (nw as i32 / 2, nh as i32 / 2),
        text_style(NOTE_PX).pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    let plot = if multi {
        // Which colour is which obstacle.
        let (legend, plot) = plot.split_vertically(26);
        let mut items: Vec<(Glyph, String)> = (0..d.obstacles.len())
            .map(|k| {
                (
                    Glyph::Line(C_OBSTACLES[k % C_OBSTACLES.len()], 2),
                    format!("obstacle {}", k),
                )
            })
            .collect();
        items.push((Glyph::Dashed(C_SHADOW, 2), "unperturbed".into()));
        legend_row(&legend, &items)?;
        plot
    } else {
        plot
    };

    let gaps: Vec<Vec<(f64, f64)>> = d
        .obstacles
        .iter()
        .enumerate()
        .map(|(k, _)| p.series(|i| gap(&d.rho[i], &obstacle_at(d, k, i)) * 1e3))
        .collect();
    let gaps_un: Vec<Vec<(f64, f64)>> = d
        .obstacles
        .iter()
        .enumerate()
        .map(|(k, _)| p.series(|i| gap(&d.rho_un[i], &obstacle_at(d, k, i)) * 1e3))
        .collect();
    let all = gaps.iter().chain(&gaps_un).flatten().map(|q| q.1);
    let (y0, y1) = range_with_margin(all.chain([0.0]), 0.06);
    let (t0, t1) = p.t_range;
    let time = TimePanel {
        margin: 8,
        margin_right: 8,
        x_label_area: 40,
        y_label_area: 70,
        caption: None,
        x_desc: Some("t (s)"),
        y_desc: "distance (mm)",
        y_labels: 5,
    };
    let mut chart = time.chart(&plot, (t0, t1), (y0, y1), &p.intervals)?;
    chart.draw_series(LineSeries::new(
        [(t0, 0.0), (t1, 0.0)],
        C_SPHERE.stroke_width(2),
    ))?;
    for (k, (g, gu)) in gaps.iter().zip(&gaps_un).enumerate() {
        let color = if multi {
            C_OBSTACLES[k % C_OBSTACLES.len()]
        } else {
            C_GUIDED
        };
        let un_color = if multi { color } else { C_UNPERTURBED };
        chart.draw_series(dashed(gu.iter().copied(), un_color, 2))?;
        chart.draw_series(LineSeries::new(g.iter().copied(), color.stroke_width(2)))?;
    }
    chart.draw_series(std::iter::once(Circle::new(
        (tq, c.gap * 1e3),
        6,
        BLACK.stroke_width(2),
    )))?;
    Ok(())
}
