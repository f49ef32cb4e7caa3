//! Typed access to JSON fields with errors that name the file, the element and the field.

use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;
use std::path::Path;

/// Largest `|R Rᵀ - I|` entry accepted for a rotation read from a file. The published rigs
/// print 15 or more digits, so a genuine rotation passes by eight orders of magnitude.
pub(crate) const ROTATION_TOL: f64 = 1e-6;

/// Reads a JSON file.
pub(crate) fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(path, format!("not valid JSON: {e}")))
}

/// Where in a file a value sits, for error messages (`cameras[2] (00_16)`).
pub(crate) struct At<'a> {
    pub path: &'a Path,
    pub at: String,
}

impl<'a> At<'a> {
    pub fn new(path: &'a Path, at: impl Into<String>) -> Self {
        Self {
            path,
            at: at.into(),
        }
    }

    pub fn err(&self, key: &str, what: impl std::fmt::Display) -> Error {
        if self.at.is_empty() {
            Error::parse(self.path, format!("field `{key}`: {what}"))
        } else {
            Error::parse(self.path, format!("{}: field `{key}`: {what}", self.at))
        }
    }

    pub fn get<'v>(&self, obj: &'v Value, key: &str) -> Result<&'v Value> {
        match obj {
            Value::Object(map) => map.get(key).ok_or_else(|| self.err(key, "missing")),
            _ => Err(self.err(key, "the enclosing value is not an object")),
        }
    }

    pub fn str<'v>(&self, obj: &'v Value, key: &str) -> Result<&'v str> {
        self.get(obj, key)?
            .as_str()
            .ok_or_else(|| self.err(key, "expected a string"))
    }

    pub fn f64(&self, obj: &Value, key: &str) -> Result<f64> {
        number(self.get(obj, key)?).ok_or_else(|| self.err(key, "expected a finite number"))
    }

    pub fn i64(&self, obj: &Value, key: &str) -> Result<i64> {
        self.get(obj, key)?
            .as_i64()
            .ok_or_else(|| self.err(key, "expected an integer"))
    }

    pub fn array<'v>(&self, obj: &'v Value, key: &str) -> Result<&'v Vec<Value>> {
        self.get(obj, key)?
            .as_array()
            .ok_or_else(|| self.err(key, "expected an array"))
    }

    /// A flat array of exactly `N` finite numbers.
    pub fn numbers<const N: usize>(&self, obj: &Value, key: &str) -> Result<[f64; N]> {
        let v = flat_numbers(self.get(obj, key)?)
            .ok_or_else(|| self.err(key, format!("expected an array of {N} finite numbers")))?;
        v.try_into().map_err(|v: Vec<f64>| {
            self.err(key, format!("expected {N} numbers, found {}", v.len()))
        })
    }

    /// A 3×3 matrix written as three rows of three numbers.
    pub fn matrix3(&self, obj: &Value, key: &str) -> Result<Matrix3<f64>> {
        let rows = self.array(obj, key)?;
        let bad = || self.err(key, "expected 3 rows of 3 finite numbers");
        if rows.len() != 3 {
            return Err(self.err(
                key,
                format!("expected 3 rows of 3 numbers, found {} rows", rows.len()),
            ));
        }
        let mut m = Matrix3::zeros();
        for (i, row) in rows.iter().enumerate() {
            let r = flat_numbers(row).ok_or_else(bad)?;
            if r.len() != 3 {
                return Err(self.err(key, format!("row {i} has {} numbers, expected 3", r.len())));
            }
            for (j, v) in r.into_iter().enumerate() {
                m[(i, j)] = v;
            }
        }
        Ok(m)
    }

    /// A 3-vector written flat (`[x, y, z]`) or as a column (`[[x], [y], [z]]`).
    pub fn vector3(&self, obj: &Value, key: &str) -> Result<Vector3<f64>> {
        let v = self.get(obj, key)?;
        let flat: Option<Vec<f64>> = v.as_array().and_then(|items| {
            items
                .iter()
                .map(|x| match x {
                    Value::Array(inner) if inner.len() == 1 => number(&inner[0]),
                    other => number(other),
                })
                .collect()
        });
        match flat {
            Some(f) if f.len() == 3 => Ok(Vector3::new(f[0], f[1], f[2])),
            Some(f) => Err(self.err(key, format!("expected 3 numbers, found {}", f.len()))),
            None => Err(self.err(key, "expected [x, y, z] or [[x], [y], [z]]")),
        }
    }

    /// A rotation: orthonormal to [`ROTATION_TOL`] with determinant +1. The matrix is returned
    /// as read; [`crate::camera::Pose::new`] removes the rounding.
    pub fn rotation(&self, obj: &Value, key: &str) -> Result<Matrix3<f64>> {
        let r = self.matrix3(obj, key)?;
        let dev = (r * r.transpose() - Matrix3::identity()).amax();
        if dev > ROTATION_TOL {
            return Err(self.err(
                key,
                format!("not a rotation: |R Rᵀ - I| = {dev:.3e} exceeds {ROTATION_TOL:e}"),
            ));
        }
        if r.determinant() < 0.0 {
            return Err(self.err(key, "not a rotation: determinant is -1 (a reflection)"));
        }
        Ok(r)
    }
}

fn number(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

fn flat_numbers(v: &Value) -> Option<Vec<f64>> {
    v.as_array()?.iter().map(number).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn errors_name_file_element_and_field() {
        let p = Path::new("cal.json");
        let at = At::new(p, "cameras[1] (00_01)");
        let v =
            json!({"K": [[1, 0, 0], [0, 1], [0, 0, 1]], "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1.1]]});
        let e = at.matrix3(&v, "K").unwrap_err().to_string();
        assert!(e.contains("cal.json") && e.contains("cameras[1] (00_01)") && e.contains("`K`"));
        assert!(e.contains("row 1"), "{e}");
        let e = at.rotation(&v, "R").unwrap_err().to_string();
        assert!(e.contains("not a rotation"), "{e}");
        let e = at.get(&v, "t").unwrap_err().to_string();
        assert!(e.contains("`t`: missing"), "{e}");
        let refl = json!({"R": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]});
        assert!(
            at.rotation(&refl, "R")
                .unwrap_err()
                .to_string()
                .contains("reflection")
        );
    }

    #[test]
    fn vectors_read_flat_or_as_columns() {
        let p = Path::new("x.json");
        let at = At::new(p, "");
        let v = json!({"a": [1, 2, 3], "b": [[1], [2], [3]], "c": [1, 2]});
        assert_eq!(at.vector3(&v, "a").unwrap(), Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(at.vector3(&v, "b").unwrap(), Vector3::new(1.0, 2.0, 3.0));
        assert!(at.vector3(&v, "c").is_err());
        assert_eq!(at.numbers::<2>(&v, "c").unwrap(), [1.0, 2.0]);
        assert!(
            at.numbers::<3>(&v, "c")
                .unwrap_err()
                .to_string()
                .contains("found 2")
        );
    }
}
