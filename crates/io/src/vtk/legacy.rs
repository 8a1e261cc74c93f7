//! Reading legacy `.vtk` point sets (ASCII or big-endian BINARY).

use super::{bad, PointSet, VtkType};
use crate::frame::FrameError;
use std::path::Path;

/// Reads a legacy `.vtk` file's points and point data (`SCALARS`, `VECTORS`, `NORMALS`,
/// `FIELD` arrays); ASCII or BINARY (big-endian), any dataset that lists `POINTS`. Cells
/// are skipped (both the 4.x and the 5.x `OFFSETS`/`CONNECTIVITY` layout).
pub fn read_legacy_vtk(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
    let mut r = Legacy::open(bytes, path)?;
    let mut set = PointSet::default();
    let mut n = 0usize;
    let mut saw_points = false;
    let mut in_point_data = false;
    while let Some(line) = r.keyword_line() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let key = w[0].to_ascii_uppercase();
        let num = |i: usize| -> Result<usize, FrameError> {
            w.get(i)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| bad(path, format!("bad line `{line}`")))
        };
        match key.as_str() {
            "DATASET" => {}
            "POINTS" => {
                saw_points = true;
                n = num(1)?;
                let v = r.values(3 * n, r.ty(w.get(2).copied().unwrap_or("float"))?)?;
                set.positions = v
                    .chunks_exact(3)
                    .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                    .collect();
            }
            "VERTICES" | "LINES" | "POLYGONS" | "TRIANGLE_STRIPS" | "CELLS" => {
                r.skip_cells(num(1)?, num(2)?)?;
            }
            "CELL_TYPES" => {
                r.values(num(1)?, VtkType::I32)?;
            }
            "POINT_DATA" => in_point_data = true,
            "CELL_DATA" => in_point_data = false,
            "METADATA" => r.skip_metadata(),
            "SCALARS" | "VECTORS" | "NORMALS" => {
                if !in_point_data {
                    return Err(bad(
                        path,
                        format!("`{line}` outside POINT_DATA is not supported"),
                    ));
                }
                set.arrays.push(r.attribute(&key, &w, n)?);
            }
            "FIELD" => r.field(num(2)?, n, in_point_data, &mut set)?,
            "LOOKUP_TABLE" => {
                let k = num(2)?;
                r.values(4 * k, VtkType::F32)?;
            }
            other => {
                return Err(bad(
                    path,
                    format!("legacy VTK keyword `{other}` is not supported"),
                ))
            }
        }
    }
    if !saw_points {
        return Err(bad(path, "no POINTS section"));
    }
    Ok(set)
}

/// A cursor over a legacy file's lines and values.
struct Legacy<'a> {
    b: &'a [u8],
    pos: usize,
    binary: bool,
    path: &'a Path,
}

impl<'a> Legacy<'a> {
    /// Reads the three header lines: the `# vtk DataFile` mark, the title, ASCII or BINARY.
    fn open(b: &'a [u8], path: &'a Path) -> Result<Self, FrameError> {
        let mut r = Legacy {
            b,
            pos: 0,
            binary: false,
            path,
        };
        let first = r.line().unwrap_or("");
        if !first.starts_with("# vtk DataFile") {
            return Err(bad(
                path,
                "not a legacy VTK file (no `# vtk DataFile` line)",
            ));
        }
        let _title = r.line();
        match r.keyword_line().map(|l| l.to_ascii_uppercase()) {
            Some(l) if l == "BINARY" => r.binary = true,
            Some(l) if l == "ASCII" => {}
            other => {
                return Err(bad(
                    path,
                    format!("expected ASCII or BINARY, found {other:?}"),
                ))
            }
        }
        Ok(r)
    }

    fn ty(&self, s: &str) -> Result<VtkType, FrameError> {
        VtkType::from_vtk_name(s).ok_or_else(|| bad(self.path, format!("unknown data type `{s}`")))
    }

    fn line(&mut self) -> Option<&'a str> {
        if self.pos >= self.b.len() {
            return None;
        }
        let rest = &self.b[self.pos..];
        let end = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
        self.pos += (end + 1).min(rest.len());
        std::str::from_utf8(&rest[..end]).ok().map(|s| s.trim())
    }

    /// The next non-empty line.
    fn keyword_line(&mut self) -> Option<&'a str> {
        loop {
            let l = self.line()?;
            if !l.is_empty() {
                return Some(l);
            }
        }
    }

    /// Skips a cell section of `cells` cells and `size` values: the 4.x layout (one list)
    /// or the 5.x one (`OFFSETS type` + cells values, `CONNECTIVITY type` + size values).
    fn skip_cells(&mut self, cells: usize, size: usize) -> Result<(), FrameError> {
        let save = self.pos;
        match self.keyword_line() {
            Some(l) if l.to_ascii_uppercase().starts_with("OFFSETS") => {
                let t = self.ty(l.split_whitespace().nth(1).unwrap_or("vtktypeint64"))?;
                self.values(cells, t)?;
                let l = self.keyword_line().unwrap_or("");
                let t = self.ty(l.split_whitespace().nth(1).unwrap_or("vtktypeint64"))?;
                self.values(size, t)?;
            }
            _ => {
                self.pos = save;
                self.values(size, VtkType::I32)?;
            }
        }
        Ok(())
    }

    /// Skips a `METADATA` block, up to the blank line that ends it.
    fn skip_metadata(&mut self) {
        while let Some(l) = self.line() {
            if l.is_empty() {
                break;
            }
        }
    }

    /// A `SCALARS`, `VECTORS` or `NORMALS` point array (the words of its line in `w`).
    fn attribute(
        &mut self,
        key: &str,
        w: &[&str],
        n: usize,
    ) -> Result<(String, usize, Vec<f32>), FrameError> {
        let name = w.get(1).copied().unwrap_or("").to_string();
        let t = self.ty(w.get(2).copied().unwrap_or("float"))?;
        let comps = if key == "SCALARS" {
            w.get(3).and_then(|v| v.parse().ok()).unwrap_or(1)
        } else {
            3
        };
        if key == "SCALARS" {
            let save = self.pos;
            match self.keyword_line() {
                Some(l) if l.to_ascii_uppercase().starts_with("LOOKUP_TABLE") => {}
                _ => self.pos = save,
            }
        }
        let v = self.values(n * comps, t)?;
        Ok((name, comps, v.into_iter().map(|x| x as f32).collect()))
    }

    /// A `FIELD` of `arrays` arrays: `TIME` sets the time, point-sized arrays in
    /// POINT_DATA become point arrays, others are skipped.
    fn field(
        &mut self,
        arrays: usize,
        n: usize,
        in_point_data: bool,
        set: &mut PointSet,
    ) -> Result<(), FrameError> {
        for _ in 0..arrays {
            let l = self.keyword_line().unwrap_or("");
            let a: Vec<&str> = l.split_whitespace().collect();
            let bad_line = || bad(self.path, format!("bad FIELD line `{l}`"));
            let (name, comps, tuples) = match a[..] {
                [name, c, t, _] => (
                    name.to_string(),
                    c.parse::<usize>().map_err(|_| bad_line())?,
                    t.parse::<usize>().map_err(|_| bad_line())?,
                ),
                _ => return Err(bad_line()),
            };
            let v = self.values(comps * tuples, self.ty(a[3])?)?;
            if name == "TIME" && tuples == 1 {
                set.time = v.first().copied();
            } else if in_point_data && tuples == n {
                set.arrays
                    .push((name, comps, v.into_iter().map(|x| x as f32).collect()));
            }
        }
        Ok(())
    }

    /// `count` values of type `ty`: raw big-endian in a BINARY file, words in an ASCII one.
    fn values(&mut self, count: usize, ty: VtkType) -> Result<Vec<f64>, FrameError> {
        if self.binary {
            self.binary_values(count, ty)
        } else {
            self.ascii_values(count)
        }
    }

    fn binary_values(&mut self, count: usize, ty: VtkType) -> Result<Vec<f64>, FrameError> {
        let len = count * ty.size();
        let b = self
            .b
            .get(self.pos..self.pos + len)
            .ok_or(FrameError::Truncated {
                path: self.path.to_path_buf(),
                expected: count,
                found: (self.b.len().saturating_sub(self.pos)) / ty.size(),
            })?;
        self.pos += len;
        Ok(b.chunks_exact(ty.size())
            .map(|c| ty.decode(c, false))
            .collect())
    }

    fn ascii_values(&mut self, count: usize) -> Result<Vec<f64>, FrameError> {
        let mut out = Vec::with_capacity(count);
        while out.len() < count {
            while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            let start = self.pos;
            while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if start == self.pos {
                return Err(FrameError::Truncated {
                    path: self.path.to_path_buf(),
                    expected: count,
                    found: out.len(),
                });
            }
            let t = std::str::from_utf8(&self.b[start..self.pos]).unwrap_or("");
            out.push(
                t.parse()
                    .map_err(|_| bad(self.path, format!("`{t}` is not a number")))?,
            );
        }
        Ok(out)
    }
}
