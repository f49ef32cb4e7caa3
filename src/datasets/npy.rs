//! numpy's `.npy` arrays and `.npz` archives (a zip of `.npy` files, as `np.savez` and
//! `np.savez_compressed` write them), for little-endian `float32` / `float64` data and for
//! object arrays (stored as a pickle of the array, read with [`super::pickle`]).
//!
//! Format: `\x93NUMPY`, major and minor version, a header length (`u16` in version 1, `u32` in
//! 2 and 3), then a Python dict literal `{'descr': '<f4', 'fortran_order': False, 'shape':
//! (3, 32, 3), }` and the data (numpy's `lib/format.py`).
//!
//! # Example
//!
//! ```
//! use gcpose::datasets::npy::{ArrayData, NdArray, Npz, ndarray_from_pickle, parse_npy};
//! use gcpose::datasets::pickle::Value;
//!
//! // A 2 x 2 float64 array as `np.save` writes it: magic, version 1.0, header, data.
//! let mut header = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }".to_string();
//! while (10 + header.len() + 1) % 64 != 0 {
//!     header.push(' ');
//! }
//! header.push('\n');
//! let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
//! bytes.extend((header.len() as u16).to_le_bytes());
//! bytes.extend(header.as_bytes());
//! for x in [1.0f64, 2.0, 3.0, 4.0] {
//!     bytes.extend(x.to_le_bytes());
//! }
//! let a: NdArray = parse_npy(&bytes).expect("a valid .npy");
//! assert_eq!((a.shape.as_slice(), a.dtype()), (&[2, 2][..], "float64"));
//! assert_eq!(a.to_f64(), Some(vec![1.0, 2.0, 3.0, 4.0]));
//! assert!(parse_npy(&bytes[..8]).is_err());
//!
//! // The same array pickled, as object arrays hold their items.
//! let global = |module: &str, name: &str| Box::new(Value::Global { module: module.into(), name: name.into() });
//! let dtype = Value::Object {
//!     callable: global("numpy", "dtype"),
//!     args: Box::new(Value::Tuple(vec![Value::Str("f8".into()), Value::Bool(false), Value::Bool(true)])),
//!     state: Some(Box::new(Value::Tuple(vec![Value::Int(3), Value::Str("<".into())]))),
//! };
//! let data: Vec<u8> = bytes[bytes.len() - 32..].to_vec();
//! let pickled = Value::Object {
//!     callable: global("numpy.core.multiarray", "_reconstruct"),
//!     args: Box::new(Value::Tuple(vec![])),
//!     state: Some(Box::new(Value::Tuple(vec![
//!         Value::Int(1),
//!         Value::Tuple(vec![Value::Int(2), Value::Int(2)]),
//!         dtype,
//!         Value::Bool(false),
//!         Value::Bytes(data.into()),
//!     ]))),
//! };
//! assert_eq!(ndarray_from_pickle(&pickled).expect("an array"), a);
//!
//! // An archive: plain arrays, and a dict saved as a 0-d object array.
//! let mut z = Npz::open("tests/fixtures/datasets/arrays.npz".as_ref())?;
//! assert_eq!(z.keys(), ["a", "b", "c"]);
//! assert_eq!(z.array("b")?.data, ArrayData::F32(vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5]));
//! let mut h36m = Npz::open("tests/fixtures/datasets/data_3d_h36m.npz".as_ref())?;
//! let poses = h36m.array("positions_3d")?;
//! let dict = poses.object_item().expect("a pickled dict");
//! assert!(dict.get("S1").is_some() && poses.to_f64().is_none());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::pickle::{self, Value};
use crate::{Error, Result};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// The elements of an array, in C (row-major) order whatever the file's order.
///
/// Example: [the module's](crate::datasets::npy#example).
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    /// `float32`.
    F32(Vec<f32>),
    /// `float64`.
    F64(Vec<f64>),
    /// Python objects (dtype `O`).
    Object(Vec<Value>),
}

/// An n-dimensional array.
///
/// Example: [the module's](crate::datasets::npy#example).
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    /// The shape; empty for a 0-d array (one element).
    pub shape: Vec<usize>,
    /// The elements, C order.
    pub data: ArrayData,
}

impl NdArray {
    /// Numeric elements as `f64` (`None` for an object array).
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn to_f64(&self) -> Option<Vec<f64>> {
        match &self.data {
            ArrayData::F32(v) => Some(v.iter().map(|&x| x as f64).collect()),
            ArrayData::F64(v) => Some(v.clone()),
            ArrayData::Object(_) => None,
        }
    }

    /// The single element of a 0-d object array (how `np.save` stores a dict).
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn object_item(&self) -> Option<&Value> {
        match &self.data {
            ArrayData::Object(v) if self.shape.is_empty() && v.len() == 1 => v.first(),
            _ => None,
        }
    }

    /// `numpy`-style dtype name, for messages.
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn dtype(&self) -> &'static str {
        match self.data {
            ArrayData::F32(_) => "float32",
            ArrayData::F64(_) => "float64",
            ArrayData::Object(_) => "object",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Dtype {
    F32,
    F64,
    Object,
}

fn dtype_of(descr: &str) -> std::result::Result<Dtype, String> {
    match descr {
        "<f4" | "=f4" | "f4" => Ok(Dtype::F32),
        "<f8" | "=f8" | "f8" => Ok(Dtype::F64),
        "|O" | "O" | "|O8" | "O8" | "<O" | "=O" => Ok(Dtype::Object),
        other => Err(format!(
            "dtype '{other}' is not supported (little-endian float32 / float64 or object only)"
        )),
    }
}

fn decode(dtype: Dtype, bytes: &[u8], count: usize) -> std::result::Result<ArrayData, String> {
    let size = match dtype {
        Dtype::F32 => 4,
        Dtype::F64 => 8,
        Dtype::Object => return Err("object data is a pickle, not raw bytes".into()),
    };
    let need = count
        .checked_mul(size)
        .ok_or_else(|| "array too large".to_string())?;
    if bytes.len() < need {
        return Err(format!(
            "data holds {} bytes, the shape needs {need}",
            bytes.len()
        ));
    }
    let b = &bytes[..need];
    Ok(match dtype {
        Dtype::F32 => ArrayData::F32(
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        _ => ArrayData::F64(
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect(),
        ),
    })
}

/// The number of elements of an array of `shape`; an error when it overflows (a corrupt
/// header), before any buffer is sized by it.
fn element_count(shape: &[usize]) -> std::result::Result<usize, String> {
    shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| format!("shape {shape:?}: too many elements"))
}

/// Reorders Fortran-order (column-major) elements into C order.
fn fortran_to_c<T: Clone>(v: &[T], shape: &[usize]) -> Vec<T> {
    if shape.len() < 2 {
        return v.to_vec();
    }
    let n = v.len();
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    // Column-major strides.
    let mut strides = vec![1usize; shape.len()];
    for d in 1..shape.len() {
        strides[d] = strides[d - 1] * shape[d - 1];
    }
    for _ in 0..n {
        out.push(v[idx.iter().zip(&strides).map(|(i, s)| i * s).sum::<usize>()].clone());
        for d in (0..shape.len()).rev() {
            idx[d] += 1;
            if idx[d] < shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

fn reorder(data: ArrayData, shape: &[usize], fortran: bool) -> ArrayData {
    if !fortran {
        return data;
    }
    match data {
        ArrayData::F32(v) => ArrayData::F32(fortran_to_c(&v, shape)),
        ArrayData::F64(v) => ArrayData::F64(fortran_to_c(&v, shape)),
        ArrayData::Object(v) => ArrayData::Object(fortran_to_c(&v, shape)),
    }
}

/// The value after `'key':` in the header dict literal.
fn header_field<'h>(header: &'h str, key: &str) -> std::result::Result<&'h str, String> {
    let pat = format!("'{key}':");
    let i = header
        .find(&pat)
        .ok_or_else(|| format!("header has no '{key}'"))?;
    Ok(header[i + pat.len()..].trim_start())
}

fn parse_header(header: &str) -> std::result::Result<(Dtype, bool, Vec<usize>), String> {
    let d = header_field(header, "descr")?;
    let descr = d
        .strip_prefix('\'')
        .and_then(|s| s.split('\'').next())
        .ok_or_else(|| {
            "header 'descr' is not a quoted string (structured dtypes are not supported)"
                .to_string()
        })?;
    let dtype = dtype_of(descr)?;
    let f = header_field(header, "fortran_order")?;
    let fortran = if f.starts_with("True") {
        true
    } else if f.starts_with("False") {
        false
    } else {
        return Err("header 'fortran_order' is neither True nor False".into());
    };
    let s = header_field(header, "shape")?;
    let inner = s
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| "header 'shape' is not a tuple".to_string())?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| t.trim_end_matches('L').parse::<usize>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|_| format!("header 'shape' ({inner}) is not a tuple of integers"))?;
    Ok((dtype, fortran, shape))
}

/// Parses a `.npy` file's bytes. Errors name the header field or the pickle opcode at fault.
///
/// Example: [the module's](crate::datasets::npy#example).
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<NdArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file (no \\x93NUMPY magic)".into());
    }
    let major = bytes[6];
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(".npy header truncated".into());
            }
            let l = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (l as usize, 12)
        }
        v => return Err(format!(".npy format version {v} is not supported")),
    };
    let end = start + len;
    if bytes.len() < end {
        return Err(".npy header truncated".into());
    }
    let header = String::from_utf8_lossy(&bytes[start..end]);
    let (dtype, fortran, shape) = parse_header(&header)?;
    let count = element_count(&shape)?;
    let body = &bytes[end..];
    if dtype == Dtype::Object {
        let value = pickle::loads(body)?;
        let arr = ndarray_from_pickle(&value)?;
        if arr.shape != shape {
            return Err(format!(
                "pickled array has shape {:?}, the header says {shape:?}",
                arr.shape
            ));
        }
        return Ok(arr);
    }
    let data = decode(dtype, body, count)?;
    Ok(NdArray {
        data: reorder(data, &shape, fortran),
        shape,
    })
}

fn is_reconstruct(v: &Value) -> bool {
    ["numpy.core.multiarray", "numpy._core.multiarray"]
        .iter()
        .any(|m| v.is_global(m, "_reconstruct"))
}

/// The descr (`<f4`, `|O`, ...) of a pickled `numpy.dtype(...)` object.
fn pickled_descr(v: &Value) -> std::result::Result<String, String> {
    let Value::Object {
        callable,
        args,
        state,
    } = v
    else {
        return Err(format!("expected a numpy.dtype, found a {}", v.kind()));
    };
    if !(callable.is_global("numpy", "dtype")) {
        return Err("expected a numpy.dtype".into());
    }
    let kind = args
        .as_seq()
        .and_then(|a| a.first())
        .and_then(Value::as_str)
        .ok_or("numpy.dtype without a type string")?;
    let order = state
        .as_deref()
        .and_then(Value::as_seq)
        .and_then(|s| s.get(1))
        .and_then(Value::as_str)
        .unwrap_or("|");
    Ok(if kind.starts_with('O') {
        "|O".to_string()
    } else {
        format!("{order}{kind}")
    })
}

/// Interprets a pickled numpy array: `numpy.core.multiarray._reconstruct(ndarray, (0,), b'b')`
/// built with the state `(version, shape, dtype, is_fortran, data)`, where `data` is the raw
/// bytes, or a list of objects for an object array.
///
/// Example: [the module's](crate::datasets::npy#example).
pub fn ndarray_from_pickle(v: &Value) -> std::result::Result<NdArray, String> {
    let Value::Object {
        callable, state, ..
    } = v
    else {
        return Err(format!("expected a numpy array, found a {}", v.kind()));
    };
    if !is_reconstruct(callable) {
        return Err(format!(
            "expected a numpy array, found a call to {callable:?}"
        ));
    }
    let st = state
        .as_deref()
        .and_then(Value::as_seq)
        .ok_or("numpy array without its state tuple")?;
    // Version 1 states lead with the version number; version 0 ones do not.
    let st = match st.len() {
        5 => &st[1..],
        4 => st,
        n => return Err(format!("numpy array state has {n} items, expected 5")),
    };
    let shape = st[0]
        .as_seq()
        .ok_or("numpy array shape is not a tuple")?
        .iter()
        .map(|d| d.as_int().and_then(|i| usize::try_from(i).ok()))
        .collect::<Option<Vec<_>>>()
        .ok_or("numpy array shape holds a non-integer")?;
    let dtype = dtype_of(&pickled_descr(&st[1])?)?;
    let fortran = matches!(st[2], Value::Bool(true) | Value::Int(1));
    let count = element_count(&shape)?;
    let data = match (&st[3], dtype) {
        (Value::List(items), Dtype::Object) => {
            if items.len() != count {
                return Err(format!(
                    "object array holds {} items, its shape {shape:?} needs {count}",
                    items.len()
                ));
            }
            ArrayData::Object(items.clone())
        }
        (Value::Bytes(b), d) if d != Dtype::Object => decode(d, b, count)?,
        (other, _) => {
            return Err(format!(
                "numpy array data is a {} for dtype {dtype:?}",
                other.kind()
            ));
        }
    };
    Ok(NdArray {
        data: reorder(data, &shape, fortran),
        shape,
    })
}

/// An open `.npz` archive.
///
/// Example: [the module's](crate::datasets::npy#example).
pub struct Npz {
    path: PathBuf,
    archive: zip::ZipArchive<BufReader<File>>,
}

impl Npz {
    /// Opens an archive written by `np.savez` or `np.savez_compressed`.
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let archive = zip::ZipArchive::new(BufReader::new(file))
            .map_err(|e| Error::parse(path, format!("not a .npz (zip) archive: {e}")))?;
        Ok(Self {
            path: path.to_path_buf(),
            archive,
        })
    }

    /// The array names (`np.savez` keywords), in archive order.
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn keys(&self) -> Vec<String> {
        self.archive
            .file_names()
            .map(|n| n.strip_suffix(".npy").unwrap_or(n).to_string())
            .collect()
    }

    /// The array saved under `key`. Errors name the archive and the key.
    ///
    /// Example: [the module's](crate::datasets::npy#example).
    pub fn array(&mut self, key: &str) -> Result<NdArray> {
        let name = format!("{key}.npy");
        let keys = self.keys().join(", ");
        let mut entry = self.archive.by_name(&name).map_err(|_| {
            Error::parse(
                &self.path,
                format!("no array `{key}` in the archive (it holds: {keys})"),
            )
        })?;
        // The declared size only sizes the buffer (capped: a corrupt header may claim any).
        let mut bytes = Vec::with_capacity(entry.size().min(1 << 26) as usize);
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| Error::parse(&self.path, format!("array `{key}`: {e}")))?;
        parse_npy(&bytes).map_err(|m| Error::parse(&self.path, format!("array `{key}`: {m}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(header: &str, body: &[u8]) -> Vec<u8> {
        let mut h = header.to_string();
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((h.len() as u16).to_le_bytes());
        out.extend(h.as_bytes());
        out.extend(body);
        out
    }

    #[test]
    fn reads_c_and_fortran_order() {
        let body: Vec<u8> = [0.0f32, 1.0, 2.0, 3.0, 4.0, 5.0]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let c = parse_npy(&npy(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }",
            &body,
        ))
        .unwrap();
        assert_eq!(c.shape, [2, 3]);
        assert_eq!(c.to_f64().unwrap(), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        // The same bytes in Fortran order are the columns [0, 1], [2, 3], [4, 5].
        let f = parse_npy(&npy(
            "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }",
            &body,
        ))
        .unwrap();
        assert_eq!(f.to_f64().unwrap(), [0.0, 2.0, 4.0, 1.0, 3.0, 5.0]);
    }

    #[test]
    fn bad_headers_and_short_data_are_errors() {
        let e = parse_npy(&npy(
            "{'descr': '<i4', 'fortran_order': False, 'shape': (2,), }",
            &[0; 8],
        ))
        .unwrap_err();
        assert!(e.contains("'<i4'"), "{e}");
        let e = parse_npy(&npy(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }",
            &[0; 8],
        ))
        .unwrap_err();
        assert!(e.contains("needs 16"), "{e}");
        assert!(
            parse_npy(b"PK\x03\x04 not npy")
                .unwrap_err()
                .contains("magic")
        );
        let e = parse_npy(&npy("{'descr': '<f8', 'shape': (2,), }", &[0; 16])).unwrap_err();
        assert!(e.contains("fortran_order"), "{e}");
    }
}
