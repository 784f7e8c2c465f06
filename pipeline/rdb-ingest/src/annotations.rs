//! Parsers of the ETH/UCY annotation formats, each to a list of observations.
//!
//! Every error names the file and the 1-based line.

use std::path::Path;

use crate::{Error, Result};

/// Where an annotation puts an agent, in the coordinates the file uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Position {
    /// Image pixels (row, col), origin top-left.
    Pixel {
        /// Row.
        row: f64,
        /// Column.
        col: f64,
    },
    /// Normalised image coordinates (row / H, col / W), as `pixel_pos.csv`.
    Normalized {
        /// Row / height.
        row: f64,
        /// Column / width.
        col: f64,
    },
    /// UCY spline coordinates: pixels from the image centre, y up.
    Centered {
        /// Right of the centre.
        x: f64,
        /// Above the centre.
        y: f64,
    },
    /// Ground plane in meters.
    World {
        /// x.
        x: f64,
        /// y.
        y: f64,
    },
}

/// One agent at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Frame number (25 fps video frames for ETH/UCY).
    pub frame: i64,
    /// Agent id.
    pub id: i64,
    /// Position.
    pub position: Position,
}

/// The annotation formats ingest reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// BIWI `obsmat.txt`: `frame ped x z y vx vz vy`, meters.
    Obsmat,
    /// `world.txt`: `frame ped x y`, meters, tab-separated.
    World,
    /// `pixel_pos.csv`: 4 rows (frame, ped, row/H, col/W), one column per observation.
    PixelPos,
    /// UCY `annotation.vsp` splines, interpolated to a frame grid.
    Vsp,
}

impl Format {
    /// The format of a file, from its name.
    pub fn of(path: &Path) -> Option<Self> {
        let name = path.file_name()?.to_str()?;
        match name {
            "obsmat.txt" => Some(Self::Obsmat),
            "world.txt" => Some(Self::World),
            "pixel_pos.csv" => Some(Self::PixelPos),
            _ if name.ends_with(".vsp") => Some(Self::Vsp),
            _ if name.ends_with(".csv") => Some(Self::PixelPos),
            _ => None,
        }
    }
}

/// Reads an annotation file; `vsp_step` is the frame grid of spline sampling.
pub fn read(path: &Path, format: Format, vsp_step: i64) -> Result<Vec<Observation>> {
    let text = std::fs::read_to_string(path).map_err(|e| rdb_core::Error::Io {
        op: "read",
        path: path.to_path_buf(),
        source: e,
    })?;
    let mut obs = match format {
        Format::Obsmat => parse_columns(path, &text, 8, |f| Position::World { x: f[2], y: f[4] }),
        Format::World => parse_columns(path, &text, 4, |f| Position::World { x: f[2], y: f[3] }),
        Format::PixelPos => parse_pixel_pos(path, &text),
        Format::Vsp => parse_vsp(path, &text, vsp_step),
    }?;
    // Stable: where a file lists an agent twice at one frame, the first entry wins.
    obs.sort_by_key(|o| (o.frame, o.id));
    obs.dedup_by_key(|o| (o.frame, o.id));
    Ok(obs)
}

fn parse_err(path: &Path, line: usize, message: impl Into<String>) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn number(path: &Path, line: usize, field: &str, what: &str) -> Result<f64> {
    let v: f64 = field
        .parse()
        .map_err(|_| parse_err(path, line, format!("{what}: {field:?} is not a number")))?;
    if !v.is_finite() {
        return Err(parse_err(
            path,
            line,
            format!("{what}: {field:?} is not finite"),
        ));
    }
    Ok(v)
}

fn integer(path: &Path, line: usize, field: &str, what: &str) -> Result<i64> {
    let v = number(path, line, field, what)?;
    if v.fract() != 0.0 {
        return Err(parse_err(
            path,
            line,
            format!("{what}: {field:?} is not a whole number"),
        ));
    }
    Ok(v as i64)
}

/// Whitespace-separated rows of `n` numbers: frame, id, then the position.
fn parse_columns(
    path: &Path,
    text: &str,
    n: usize,
    position: impl Fn(&[f64]) -> Position,
) -> Result<Vec<Observation>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != n {
            return Err(parse_err(
                path,
                i + 1,
                format!("expected {n} fields, found {}", fields.len()),
            ));
        }
        let values = fields
            .iter()
            .enumerate()
            .map(|(k, f)| number(path, i + 1, f, &format!("field {}", k + 1)))
            .collect::<Result<Vec<f64>>>()?;
        out.push(Observation {
            frame: integer(path, i + 1, fields[0], "frame")?,
            id: integer(path, i + 1, fields[1], "agent id")?,
            position: position(&values),
        });
    }
    Ok(out)
}

fn parse_pixel_pos(path: &Path, text: &str) -> Result<Vec<Observation>> {
    let rows: Vec<(usize, Vec<&str>)> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.split(',').map(str::trim).collect()))
        .collect();
    if rows.len() != 4 {
        return Err(parse_err(
            path,
            rows.last().map_or(1, |r| r.0),
            format!(
                "expected 4 rows (frame, id, row/H, col/W), found {}",
                rows.len()
            ),
        ));
    }
    let n = rows[0].1.len();
    for (line, r) in &rows {
        if r.len() != n {
            return Err(parse_err(
                path,
                *line,
                format!("{} columns, row 1 has {n}", r.len()),
            ));
        }
    }
    (0..n)
        .map(|c| {
            let col = |k: usize, what: &str| {
                number(
                    path,
                    rows[k].0,
                    rows[k].1[c],
                    &format!("{what} of column {}", c + 1),
                )
            };
            Ok(Observation {
                frame: integer(
                    path,
                    rows[0].0,
                    rows[0].1[c],
                    &format!("frame of column {}", c + 1),
                )?,
                id: integer(
                    path,
                    rows[1].0,
                    rows[1].1[c],
                    &format!("agent id of column {}", c + 1),
                )?,
                position: Position::Normalized {
                    row: col(2, "row")?,
                    col: col(3, "col")?,
                },
            })
        })
        .collect()
}

/// One control point of a UCY spline.
#[derive(Debug, Clone, Copy)]
struct ControlPoint {
    x: f64,
    y: f64,
    frame: f64,
}

/// Parses the splines and samples each on the `step` grid by linear
/// interpolation, from its first to its last control frame each rounded to
/// the nearest grid frame (extrapolating the end segments where rounding
/// goes past them): the sampling that reproduces `world.txt` of UCY, row for
/// row, to 0.1 mm.
fn parse_vsp(path: &Path, text: &str, step: i64) -> Result<Vec<Observation>> {
    // Text after " - " is a comment; blank lines carry nothing. Obstacle
    // sections (students003 ends with line and cylinder obstacles) follow the
    // splines and are not agents.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut parts = l.splitn(2, " - ");
            let data = parts.next().unwrap_or("").trim();
            (i + 1, data, parts.next().unwrap_or(""))
        })
        .filter(|(_, l, _)| !l.is_empty())
        .map(|(i, l, comment)| (i, l, comment.contains("obstacle")));
    let last_line = text.lines().count();
    let (first, header, _) = lines
        .next()
        .ok_or_else(|| parse_err(path, 1, "empty file: expected the number of splines"))?;
    let count = integer(
        path,
        first,
        header.split_whitespace().next().unwrap_or(""),
        "number of splines",
    )?;
    let mut out = Vec::new();
    for spline in 0..count {
        let (line, head, _) = lines.next().ok_or_else(|| {
            parse_err(
                path,
                last_line,
                format!("the header says {count} splines but the file ends after {spline}"),
            )
        })?;
        let fields: Vec<&str> = head.split_whitespace().collect();
        if fields.len() != 1 {
            return Err(parse_err(
                path,
                line,
                format!(
                    "expected the control point count of spline {}, found {} fields \
                     (the header says {count} splines)",
                    spline + 1,
                    fields.len()
                ),
            ));
        }
        let k = integer(path, line, fields[0], "control point count")?;
        let mut points = Vec::with_capacity(k.max(0) as usize);
        for j in 0..k {
            let (line, body, _) = lines.next().ok_or_else(|| {
                parse_err(
                    path,
                    last_line,
                    format!(
                        "spline {} ends after {j} of its {k} control points",
                        spline + 1
                    ),
                )
            })?;
            let f: Vec<&str> = body.split_whitespace().collect();
            if f.len() != 4 {
                return Err(parse_err(
                    path,
                    line,
                    format!(
                        "control point needs 4 fields (x y frame gaze), found {}",
                        f.len()
                    ),
                ));
            }
            let p = ControlPoint {
                x: number(path, line, f[0], "x")?,
                y: number(path, line, f[1], "y")?,
                frame: number(path, line, f[2], "frame")?,
            };
            number(path, line, f[3], "gaze")?;
            if let Some(prev) = points.last() {
                let prev: &ControlPoint = prev;
                if p.frame <= prev.frame {
                    return Err(parse_err(
                        path,
                        line,
                        format!("frame {} does not follow {}", p.frame, prev.frame),
                    ));
                }
            }
            points.push(p);
        }
        sample_spline(&points, spline + 1, step, &mut out);
    }
    if let Some((line, _, false)) = lines.next() {
        return Err(parse_err(
            path,
            line,
            format!("the header says {count} splines but more follow"),
        ));
    }
    Ok(out)
}

fn sample_spline(points: &[ControlPoint], id: i64, step: i64, out: &mut Vec<Observation>) {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return;
    };
    if points.len() < 2 {
        if first.frame.fract() == 0.0 && (first.frame as i64) % step == 0 {
            out.push(Observation {
                frame: first.frame as i64,
                id,
                position: Position::Centered {
                    x: first.x,
                    y: first.y,
                },
            });
        }
        return;
    }
    let nearest = |f: f64| (f / step as f64 + 0.5).floor() as i64 * step;
    let (start, end) = (nearest(first.frame), nearest(last.frame));
    let mut seg = 0;
    let mut f = start;
    while f <= end {
        let t = f as f64;
        while seg + 2 < points.len() && t > points[seg + 1].frame {
            seg += 1;
        }
        let (a, b) = (points[seg], points[seg + 1]);
        let u = (t - a.frame) / (b.frame - a.frame);
        out.push(Observation {
            frame: f,
            id,
            position: Position::Centered {
                x: a.x + u * (b.x - a.x),
                y: a.y + u * (b.y - a.y),
            },
        });
        f += step;
    }
}

/// Reads a 3x3 homography (whitespace-separated, one row per line).
pub fn read_matrix(path: &Path) -> Result<[[f64; 3]; 3]> {
    let text = std::fs::read_to_string(path).map_err(|_| Error::Missing {
        what: "homography",
        path: path.to_path_buf(),
    })?;
    let rows: Vec<(usize, Vec<&str>)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split_whitespace().collect::<Vec<_>>()))
        .filter(|(_, f)| !f.is_empty())
        .collect();
    if rows.len() != 3 {
        return Err(parse_err(
            path,
            rows.len().max(1),
            format!("expected 3 rows, found {}", rows.len()),
        ));
    }
    let mut m = [[0.0; 3]; 3];
    for (r, (line, fields)) in rows.iter().enumerate() {
        if fields.len() != 3 {
            return Err(parse_err(
                path,
                *line,
                format!("expected 3 numbers, found {}", fields.len()),
            ));
        }
        for (c, f) in fields.iter().enumerate() {
            m[r][c] = number(path, *line, f, "matrix entry")?;
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str, name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    fn err(text: &str, name: &str, format: Format) -> String {
        let (_d, p) = write(text, name);
        read(&p, format, 10).unwrap_err().to_string()
    }

    #[test]
    fn truncated_world_line_names_the_line() {
        let e = err("0\t1\t1.0\t2.0\n10\t1\t1.5\n", "world.txt", Format::World);
        assert!(
            e.ends_with("world.txt:2: expected 4 fields, found 3"),
            "{e}"
        );
    }

    #[test]
    fn non_numeric_field_names_the_line() {
        let e = err(
            "0 1 1.0 0 2.0 0 0 0\n10 1 abc 0 2.0 0 0 0\n",
            "obsmat.txt",
            Format::Obsmat,
        );
        assert!(
            e.contains("obsmat.txt:2: field 3: \"abc\" is not a number"),
            "{e}"
        );
    }

    #[test]
    fn pixel_pos_ragged_row() {
        let e = err(
            "0,10\n1,1\n0.5,0.6\n0.1\n",
            "pixel_pos.csv",
            Format::PixelPos,
        );
        assert!(e.contains("pixel_pos.csv:4: 1 columns, row 1 has 2"), "{e}");
    }

    #[test]
    fn vsp_count_disagreeing_with_body() {
        let body =
            "2 - the number of splines\n2 - Num of control points\n0 0 0 0 - p\n1 1 10 0 - p\n";
        let e = err(body, "a.vsp", Format::Vsp);
        assert!(
            e.contains("a.vsp:4: the header says 2 splines but the file ends after 1"),
            "{e}"
        );
        let body = "1 - the number of splines\n2 - n\n0 0 0 0\n1 1 10 0\n2 - n\n0 0 0 0\n";
        let e = err(body, "b.vsp", Format::Vsp);
        assert!(
            e.contains("b.vsp:5: the header says 1 splines but more follow"),
            "{e}"
        );
    }

    #[test]
    fn vsp_interpolates_and_extrapolates_to_the_nearest_grid_frame() {
        let body = "1\n3\n0 0 3 0\n10 -20 13 0\n30 -20 23 0\n";
        let (_d, p) = write(body, "c.vsp");
        let obs = read(&p, Format::Vsp, 10).unwrap();
        let frames: Vec<i64> = obs.iter().map(|o| o.frame).collect();
        // 3 rounds down to 0 (extrapolated), 23 rounds down to 20 (interpolated).
        assert_eq!(frames, vec![0, 10, 20]);
        assert_eq!(obs[0].position, Position::Centered { x: -3.0, y: 6.0 });
        assert_eq!(obs[1].position, Position::Centered { x: 7.0, y: -14.0 });
        assert_eq!(obs[2].position, Position::Centered { x: 24.0, y: -20.0 });
    }
}
