//! A reader of the numeric subset of MAT v5 files (MATLAB "Level 5 MAT-file", what MATLAB's
//! `save -v6`/`-v7` and scipy's `savemat` write), enough for Hopkins155-style track files.
//!
//! The `matfile` crate refuses files that hold integer arrays (../shared/CRATES.md), and the
//! Hopkins files hold `uint8`/`uint16` labels, so this module reads the format itself, following
//! the vendor's description ("MAT-File Format", MathWorks):
//!
//! - a 128-byte header: 116 bytes of text, 8 bytes of subsystem offset, a `u16` version
//!   (`0x0100`) and the endian indicator `IM` (little endian) or `MI` (big endian);
//! - then data elements, each an 8-byte tag (`u32` type, `u32` byte count) and its data padded
//!   to 8 bytes, or the 8-byte *small element* format (byte count < 5 in the upper 16 bits of
//!   the first word, the data in the second word);
//! - `miCOMPRESSED` (15) elements hold one zlib-compressed element;
//! - `miMATRIX` (14) elements hold the array flags (class, complex and logical bits), the
//!   dimensions, the name and the real part.
//!
//! What is read: real numeric arrays of class double, single, int8, uint8, int16, uint16,
//! int32, uint32, int64, uint64 (logical arrays too), of any number of dimensions, whatever
//! storage type the data element uses (MATLAB stores doubles in smaller integer types when
//! they fit); every value becomes an `f64`, in column-major (Fortran) order. What is skipped,
//! and listed in [`MatFile::skipped`] with the reason: complex, sparse, char, cell, struct and
//! object arrays. MAT v4 and v7.3 (HDF5) files are refused with a message saying so.
//!
//! A file that ends early, a byte count that points past the end, corrupt compressed data or
//! a data element of the wrong type is a [`MatError`] naming the file, the variable (or its
//! position when the name has not been read yet) and the byte offset, never a panic.

use std::io::Read;
use std::path::{Path, PathBuf};

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

/// A problem reading a MAT file.
#[derive(Debug, thiserror::Error)]
pub enum MatError {
    /// The file cannot be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The 128-byte header is not a MAT v5 header.
    #[error("{path}: not a MAT v5 file: {problem}")]
    NotMat {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        problem: String,
    },
    /// The file (or a compressed element) ends before the data it announces.
    #[error(
        "{path}: variable `{variable}`: truncated: {what} at byte {offset}{} needs {needed} bytes but only {available} remain",
        inner_note(.inner)
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// The variable's name, or `#k` (its position) when its name was not read.
        variable: String,
        /// Byte offset in the file (of the compressed element when `inner` is set).
        offset: u64,
        /// Byte offset inside the decompressed data of a compressed element.
        inner: Option<u64>,
        /// What was being read.
        what: String,
        /// Bytes needed.
        needed: u64,
        /// Bytes left.
        available: u64,
    },
    /// Malformed content.
    #[error("{path}: variable `{variable}`, byte {offset}{}: {problem}", inner_note(.inner))]
    Bad {
        /// The file.
        path: PathBuf,
        /// The variable's name, or `#k` (its position) when its name was not read.
        variable: String,
        /// Byte offset in the file (of the compressed element when `inner` is set).
        offset: u64,
        /// Byte offset inside the decompressed data of a compressed element.
        inner: Option<u64>,
        /// What is wrong.
        problem: String,
    },
    /// A variable the caller needs is absent or has the wrong shape.
    #[error("{path}: variable `{variable}`: {problem}")]
    Variable {
        /// The file.
        path: PathBuf,
        /// The variable.
        variable: String,
        /// What is wrong.
        problem: String,
    },
}

fn inner_note(inner: &Option<u64>) -> String {
    match inner {
        Some(i) => format!(" (byte {i} of its decompressed data)"),
        None => String::new(),
    }
}

/// The class of a numeric array (its `mxCLASS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatClass {
    /// `double` (mxDOUBLE_CLASS, 6).
    Double,
    /// `single` (7).
    Single,
    /// `int8` (8).
    Int8,
    /// `uint8` (9).
    UInt8,
    /// `int16` (10).
    Int16,
    /// `uint16` (11).
    UInt16,
    /// `int32` (12).
    Int32,
    /// `uint32` (13).
    UInt32,
    /// `int64` (14).
    Int64,
    /// `uint64` (15).
    UInt64,
}

impl MatClass {
    fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            6 => Self::Double,
            7 => Self::Single,
            8 => Self::Int8,
            9 => Self::UInt8,
            10 => Self::Int16,
            11 => Self::UInt16,
            12 => Self::Int32,
            13 => Self::UInt32,
            14 => Self::Int64,
            15 => Self::UInt64,
            _ => return None,
        })
    }

    /// Whether the class is an integer class.
    pub fn is_integer(self) -> bool {
        !matches!(self, Self::Double | Self::Single)
    }
}

fn class_name(code: u32) -> &'static str {
    match code {
        1 => "cell",
        2 => "struct",
        3 => "object",
        4 => "char",
        5 => "sparse",
        16 => "function handle",
        17 => "opaque",
        _ => "unknown",
    }
}

/// One real numeric array of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatVariable {
    /// The variable's name.
    pub name: String,
    /// Its class.
    pub class: MatClass,
    /// Whether MATLAB marked it logical.
    pub logical: bool,
    /// Its dimensions (at least two, as MATLAB stores them).
    pub dims: Vec<usize>,
    /// Its values as `f64`, column-major: element `(i0, i1, i2, ...)` is at
    /// `i0 + d0 * (i1 + d1 * (i2 + ...))`.
    pub values: Vec<f64>,
}

impl MatVariable {
    /// The value at a multi-index (column-major), `None` when outside the array. Missing
    /// trailing indices are 0; extra trailing indices must be 0.
    pub fn at(&self, index: &[usize]) -> Option<f64> {
        let mut flat = 0usize;
        let mut stride = 1usize;
        for k in 0..index.len().max(self.dims.len()) {
            let i = index.get(k).copied().unwrap_or(0);
            let d = self.dims.get(k).copied().unwrap_or(1);
            if i >= d {
                return None;
            }
            flat = flat.checked_add(i.checked_mul(stride)?)?;
            stride = stride.checked_mul(d)?;
        }
        self.values.get(flat).copied()
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether it holds no element.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

/// A variable the reader left out, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedVariable {
    /// Its name.
    pub name: String,
    /// Why (e.g. "struct arrays are not read").
    pub reason: String,
}

/// The numeric variables of a MAT v5 file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatFile {
    /// The file read.
    pub path: PathBuf,
    /// The header's descriptive text (trailing spaces and NULs removed).
    pub header_text: String,
    /// Whether the file is big endian.
    pub big_endian: bool,
    /// The real numeric arrays, in file order.
    pub variables: Vec<MatVariable>,
    /// The variables left out.
    pub skipped: Vec<SkippedVariable>,
}

impl MatFile {
    /// The numeric variable named `name`.
    pub fn get(&self, name: &str) -> Option<&MatVariable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The names of every variable, read or skipped.
    pub fn names(&self) -> Vec<String> {
        self.variables
            .iter()
            .map(|v| v.name.clone())
            .chain(self.skipped.iter().map(|s| s.name.clone()))
            .collect()
    }
}

/// Reads a MAT v5 file.
pub fn read_mat(path: &Path) -> Result<MatFile, MatError> {
    let bytes = std::fs::read(path).map_err(|source| MatError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_mat(&bytes, path)
}

/// Parses the bytes of a MAT v5 file; `path` only names the file in errors.
pub fn parse_mat(bytes: &[u8], path: &Path) -> Result<MatFile, MatError> {
    let not_mat = |problem: String| MatError::NotMat {
        path: path.to_path_buf(),
        problem,
    };
    if bytes.len() < 128 {
        return Err(not_mat(format!(
            "the file has {} bytes, shorter than the 128-byte MAT v5 header (truncated?)",
            bytes.len()
        )));
    }
    let text = String::from_utf8_lossy(&bytes[..116])
        .trim_end_matches(['\0', ' '])
        .to_string();
    if text.starts_with("MATLAB 7.3") || bytes.get(512..520) == Some(b"\x89HDF\r\n\x1a\n") {
        return Err(not_mat(
            "this is a MAT v7.3 (HDF5) file; save it with `save -v7` or scipy.io.savemat".into(),
        ));
    }
    let big = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        other => {
            return Err(not_mat(format!(
                "bytes 126-127 are {other:?}, not the endian indicator `IM` or `MI`{}",
                if bytes[..4].contains(&0) {
                    " (a MAT v4 file? only v5 is read)"
                } else {
                    ""
                }
            )));
        }
    };
    let version = if big {
        u16::from_be_bytes([bytes[124], bytes[125]])
    } else {
        u16::from_le_bytes([bytes[124], bytes[125]])
    };
    if version != 0x0100 {
        return Err(not_mat(format!(
            "header version is {version:#06x}, not 0x0100"
        )));
    }
    let mut out = MatFile {
        path: path.to_path_buf(),
        header_text: text,
        big_endian: big,
        variables: vec![],
        skipped: vec![],
    };
    let mut pos = 128usize;
    let mut k = 0usize;
    while pos < bytes.len() {
        k += 1;
        let c = Cursor {
            bytes,
            path,
            big,
            inner_of: None,
            variable: format!("#{k}"),
        };
        let tag = c.tag(pos, "the tag of a data element")?;
        let end = pos + 8 + tag.len;
        let available = bytes.len() - pos - 8;
        match tag.ty {
            MI_MATRIX => {
                if tag.len > available {
                    let name = peek_name(&c, pos + 8, bytes.len());
                    return Err(c
                        .with_name(name)
                        .truncated(pos, "the array", tag.len, available));
                }
                let mut c = c;
                read_matrix(&mut c, pos + 8, end, &mut out)?;
                pos = end;
            }
            MI_COMPRESSED => {
                let data = &bytes[pos + 8..bytes.len().min(end)];
                let inner = decompress(&c, pos, data, tag.len)?;
                let ic = Cursor {
                    bytes: &inner,
                    path,
                    big,
                    inner_of: Some(pos as u64),
                    variable: c.variable.clone(),
                };
                if tag.len > available {
                    let name = peek_name(&ic, 8, inner.len());
                    return Err(c.with_name(name).truncated(
                        pos,
                        "the compressed array",
                        tag.len,
                        available,
                    ));
                }
                let itag = ic.tag(0, "the tag of the compressed element")?;
                if itag.ty != MI_MATRIX {
                    return Err(ic.bad(
                        0,
                        format!(
                            "a compressed element holds data type {}, not miMATRIX (14)",
                            itag.ty
                        ),
                    ));
                }
                let mut ic = ic;
                read_matrix(&mut ic, 8, 8 + itag.len, &mut out)?;
                pos = end;
            }
            _ => {
                // Other top-level elements (none is defined by the format) are stepped over.
                if tag.len > available {
                    return Err(c.truncated(pos, "a data element", tag.len, available));
                }
                pos = end;
            }
        }
    }
    Ok(out)
}

/// Decompresses one miCOMPRESSED element. The inner element's own tag gives the decompressed
/// size, so a corrupt stream cannot make the reader allocate more than it announces.
fn decompress(
    c: &Cursor<'_>,
    at: usize,
    data: &[u8],
    announced: usize,
) -> Result<Vec<u8>, MatError> {
    let truncated = announced > data.len();
    let mut z = flate2::read::ZlibDecoder::new(data);
    let mut head = [0u8; 8];
    if let Err(e) = z.read_exact(&mut head) {
        if truncated {
            return Err(c.truncated(at, "the compressed array", announced, data.len()));
        }
        return Err(c.bad(at, format!("the compressed data does not decompress: {e}")));
    }
    let word = |b: &[u8]| {
        let a = [b[0], b[1], b[2], b[3]];
        if c.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    };
    let len = word(&head[4..8]) as u64;
    let mut out = head.to_vec();
    let read = z.take(len).read_to_end(&mut out);
    match read {
        Ok(n) if n as u64 == len => Ok(out),
        // A truncated stream: hand back what came so the caller can name the variable.
        _ if truncated => Ok(out),
        Ok(n) => Err(c.bad(
            at,
            format!("the compressed data ends after {n} of the {len} bytes its array announces"),
        )),
        Err(e) => Err(c.bad(at, format!("the compressed data does not decompress: {e}"))),
    }
}

/// A tag: data type, byte count and where the data starts.
struct Tag {
    ty: u32,
    len: usize,
    data: usize,
    /// Where the next element starts (padding included).
    next: usize,
}

/// Reads elements out of `bytes` (the file, or the decompressed data of one element).
struct Cursor<'a> {
    bytes: &'a [u8],
    path: &'a Path,
    big: bool,
    /// The file offset of the compressed element `bytes` came from.
    inner_of: Option<u64>,
    variable: String,
}

impl Cursor<'_> {
    fn with_name(&self, name: Option<String>) -> Cursor<'_> {
        Cursor {
            bytes: self.bytes,
            path: self.path,
            big: self.big,
            inner_of: self.inner_of,
            variable: name.unwrap_or_else(|| self.variable.clone()),
        }
    }

    fn offsets(&self, at: usize) -> (u64, Option<u64>) {
        match self.inner_of {
            Some(outer) => (outer, Some(at as u64)),
            None => (at as u64, None),
        }
    }

    fn truncated(&self, at: usize, what: &str, needed: usize, available: usize) -> MatError {
        let (offset, inner) = self.offsets(at);
        MatError::Truncated {
            path: self.path.to_path_buf(),
            variable: self.variable.clone(),
            offset,
            inner,
            what: what.to_string(),
            needed: needed as u64,
            available: available as u64,
        }
    }

    fn bad(&self, at: usize, problem: String) -> MatError {
        let (offset, inner) = self.offsets(at);
        MatError::Bad {
            path: self.path.to_path_buf(),
            variable: self.variable.clone(),
            offset,
            inner,
            problem,
        }
    }

    fn u32_at(&self, at: usize) -> Option<u32> {
        let b = self.bytes.get(at..at.checked_add(4)?)?;
        let a = [b[0], b[1], b[2], b[3]];
        Some(if self.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    /// The tag at `at`; its data must lie inside `bytes` only when read with [`Self::element`].
    fn tag(&self, at: usize, what: &str) -> Result<Tag, MatError> {
        let left = self.bytes.len().saturating_sub(at);
        let (Some(first), Some(second)) = (self.u32_at(at), self.u32_at(at + 4)) else {
            return Err(self.truncated(at, what, 8, left));
        };
        if first >> 16 != 0 {
            let len = (first >> 16) as usize;
            if len > 4 {
                return Err(self.bad(
                    at,
                    format!("a small data element announces {len} bytes (at most 4 fit)"),
                ));
            }
            return Ok(Tag {
                ty: first & 0xffff,
                len,
                data: at + 4,
                next: at + 8,
            });
        }
        let len = second as usize;
        let padded = len.div_ceil(8) * 8;
        Ok(Tag {
            ty: first,
            len,
            data: at + 8,
            next: at + 8 + padded,
        })
    }

    /// A sub-element of an array that must end by `end`: its tag and data slice.
    fn element(&self, at: usize, end: usize, what: &str) -> Result<(Tag, &[u8]), MatError> {
        if at + 8 > end {
            return Err(self.truncated(at, what, 8, end.saturating_sub(at)));
        }
        let tag = self.tag(at, what)?;
        let stop = end.min(self.bytes.len());
        if tag.data + tag.len > stop {
            return Err(self.truncated(at, what, tag.len, stop.saturating_sub(tag.data)));
        }
        let data = &self.bytes[tag.data..tag.data + tag.len];
        Ok((tag, data))
    }

    fn words(&self, data: &[u8]) -> Vec<u32> {
        data.chunks_exact(4)
            .map(|b| {
                let a = [b[0], b[1], b[2], b[3]];
                if self.big {
                    u32::from_be_bytes(a)
                } else {
                    u32::from_le_bytes(a)
                }
            })
            .collect()
    }
}

/// Tries to read the name of the array whose body starts at `body` (flags, dims, name), for
/// naming a truncated variable.
fn peek_name(c: &Cursor<'_>, body: usize, end: usize) -> Option<String> {
    let (flags, _) = c.element(body, end, "flags").ok()?;
    let (dims, _) = c.element(flags.next, end, "dims").ok()?;
    let (_, name) = c.element(dims.next, end, "name").ok()?;
    Some(String::from_utf8_lossy(name).into_owned())
}

/// Reads the miMATRIX whose body spans `body..end` of the cursor's bytes.
fn read_matrix(
    c: &mut Cursor<'_>,
    body: usize,
    end: usize,
    out: &mut MatFile,
) -> Result<(), MatError> {
    let (ftag, flags) = c.element(body, end, "the array flags")?;
    if ftag.ty != MI_UINT32 || flags.len() != 8 {
        return Err(c.bad(
            body,
            format!(
                "the array flags are {} bytes of type {}, not 8 bytes of miUINT32",
                flags.len(),
                ftag.ty
            ),
        ));
    }
    let flag_word = c.words(flags)[0];
    let class_code = flag_word & 0xff;
    let complex = flag_word & 0x0800 != 0;
    let logical = flag_word & 0x0200 != 0;

    let (dtag, dims_raw) = c.element(ftag.next, end, "the dimensions")?;
    if dtag.ty != MI_INT32 || !dims_raw.len().is_multiple_of(4) {
        return Err(c.bad(
            ftag.next,
            format!("the dimensions have type {}, not miINT32", dtag.ty),
        ));
    }
    let dims_i: Vec<i32> = c.words(dims_raw).into_iter().map(|w| w as i32).collect();

    let (ntag, name_raw) = c.element(dtag.next, end, "the array name")?;
    if ntag.ty != MI_INT8 && ntag.ty != MI_UINT8 {
        return Err(c.bad(
            dtag.next,
            format!("the array name has type {}, not miINT8", ntag.ty),
        ));
    }
    let name = String::from_utf8_lossy(name_raw).into_owned();
    c.variable = name.clone();
    if let Some(d) = dims_i.iter().find(|d| **d < 0) {
        return Err(c.bad(ftag.next, format!("a dimension is negative ({d})")));
    }
    let dims: Vec<usize> = dims_i.iter().map(|d| *d as usize).collect();

    let Some(class) = MatClass::from_code(class_code) else {
        out.skipped.push(SkippedVariable {
            name,
            reason: format!(
                "{} arrays (class {class_code}) are not read; only real numeric arrays are",
                class_name(class_code)
            ),
        });
        return Ok(());
    };
    if complex {
        out.skipped.push(SkippedVariable {
            name,
            reason: "complex arrays are not read".into(),
        });
        return Ok(());
    }
    let count = dims
        .iter()
        .try_fold(1usize, |a, d| a.checked_mul(*d))
        .ok_or_else(|| c.bad(ftag.next, format!("the dimensions {dims:?} overflow")))?;
    let at = ntag.next;
    let (rtag, real) = c.element(at, end, "the real part")?;
    let values = to_f64(rtag.ty, real, c.big).ok_or_else(|| {
        c.bad(
            at,
            format!(
                "the real part has data type {} ({} bytes), not a numeric type",
                rtag.ty,
                real.len()
            ),
        )
    })?;
    if values.len() != count {
        return Err(c.bad(
            at,
            format!(
                "the real part holds {} values but the dimensions {dims:?} need {count}",
                values.len()
            ),
        ));
    }
    out.variables.push(MatVariable {
        name,
        class,
        logical,
        dims,
        values,
    });
    Ok(())
}

/// Converts a numeric data element to `f64`; `None` for a non-numeric type or a byte count
/// that is not a multiple of the element size.
fn to_f64(ty: u32, data: &[u8], big: bool) -> Option<Vec<f64>> {
    macro_rules! conv {
        ($t:ty, $n:expr) => {{
            if !data.len().is_multiple_of($n) {
                return None;
            }
            data.chunks_exact($n)
                .map(|b| {
                    let mut a = [0u8; $n];
                    a.copy_from_slice(b);
                    (if big {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }) as f64
                })
                .collect()
        }};
    }
    Some(match ty {
        MI_INT8 => conv!(i8, 1),
        MI_UINT8 => conv!(u8, 1),
        MI_INT16 => conv!(i16, 2),
        MI_UINT16 => conv!(u16, 2),
        MI_INT32 => conv!(i32, 4),
        MI_UINT32 => conv!(u32, 4),
        MI_SINGLE => conv!(f32, 4),
        MI_DOUBLE => conv!(f64, 8),
        MI_INT64 => conv!(i64, 8),
        MI_UINT64 => conv!(u64, 8),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A little-endian MAT v5 file holding one miMATRIX built by hand.
    fn file(elements: &[Vec<u8>]) -> Vec<u8> {
        let mut b = vec![b' '; 116];
        b[..10].copy_from_slice(b"MATLAB 5.0");
        b.extend_from_slice(&[0; 8]);
        b.extend_from_slice(&0x0100u16.to_le_bytes());
        b.extend_from_slice(b"IM");
        for e in elements {
            b.extend_from_slice(e);
        }
        b
    }

    fn element(ty: u32, data: &[u8]) -> Vec<u8> {
        let mut b = ty.to_le_bytes().to_vec();
        b.extend_from_slice(&(data.len() as u32).to_le_bytes());
        b.extend_from_slice(data);
        while !b.len().is_multiple_of(8) {
            b.push(0);
        }
        b
    }

    fn small(ty: u32, data: &[u8]) -> Vec<u8> {
        let mut b = (ty | ((data.len() as u32) << 16)).to_le_bytes().to_vec();
        b.extend_from_slice(data);
        b.resize(8, 0);
        b
    }

    fn matrix(class: u32, dims: &[i32], name: &str, real: Vec<u8>) -> Vec<u8> {
        let mut body = element(MI_UINT32, &[class.to_le_bytes(), [0; 4]].concat());
        let d: Vec<u8> = dims.iter().flat_map(|d| d.to_le_bytes()).collect();
        body.extend(element(MI_INT32, &d));
        body.extend(if name.len() <= 4 {
            small(MI_INT8, name.as_bytes())
        } else {
            element(MI_INT8, name.as_bytes())
        });
        body.extend(real);
        element(MI_MATRIX, &body)
    }

    #[test]
    fn reads_small_elements_and_storage_types_other_than_the_class() {
        // A double array stored as uint8 (what MATLAB does when the values fit) in a small
        // element, and an int16 array.
        let a = matrix(6, &[1, 3], "a", small(MI_UINT8, &[1, 2, 250]));
        let b = matrix(
            10,
            &[2, 1],
            "bee",
            element(
                MI_INT16,
                &[(-3i16).to_le_bytes(), 7i16.to_le_bytes()].concat(),
            ),
        );
        let m = parse_mat(&file(&[a, b]), Path::new("t.mat")).unwrap();
        let a = m.get("a").unwrap();
        assert_eq!((a.class, a.dims.clone()), (MatClass::Double, vec![1, 3]));
        assert_eq!(a.values, vec![1.0, 2.0, 250.0]);
        assert_eq!(a.at(&[0, 2]), Some(250.0));
        assert_eq!(a.at(&[1, 0]), None);
        let b = m.get("bee").unwrap();
        assert_eq!(b.class, MatClass::Int16);
        assert_eq!(b.values, vec![-3.0, 7.0]);
    }

    #[test]
    fn skips_what_it_does_not_read_and_refuses_other_versions() {
        let s = matrix(2, &[1, 1], "st", vec![]);
        let m = parse_mat(&file(&[s]), Path::new("t.mat")).unwrap();
        assert!(m.variables.is_empty());
        assert_eq!(m.skipped[0].name, "st");
        assert!(m.skipped[0].reason.contains("struct"));
        let mut v4 = file(&[]);
        v4[126..128].copy_from_slice(b"\0\0");
        v4[..4].copy_from_slice(&[0, 0, 0, 0]);
        let e = parse_mat(&v4, Path::new("v4.mat")).unwrap_err().to_string();
        assert!(e.contains("v4"), "{e}");
        let e = parse_mat(b"short", Path::new("s.mat"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.mat") && e.contains("128"), "{e}");
    }

    #[test]
    fn wrong_counts_are_errors_naming_the_variable_and_offset() {
        let a = matrix(6, &[2, 2], "abc", element(MI_DOUBLE, &1.0f64.to_le_bytes()));
        let e = parse_mat(&file(&[a]), Path::new("t.mat")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("`abc`") && msg.contains("need 4"), "{msg}");
        assert!(matches!(e, MatError::Bad { offset, .. } if offset > 128));
    }

    #[test]
    fn every_truncation_is_an_error_never_a_panic() {
        let a = matrix(
            6,
            &[2, 3],
            "xyz",
            element(MI_DOUBLE, &[0.5f64; 6].map(f64::to_le_bytes).concat()),
        );
        let full = file(&[a]);
        parse_mat(&full, Path::new("t.mat")).unwrap();
        for cut in 0..full.len() {
            let r = parse_mat(&full[..cut], Path::new("t.mat"));
            if cut == 128 {
                assert!(r.unwrap().variables.is_empty());
            } else {
                assert!(r.is_err(), "cut at {cut}");
            }
        }
    }
}
