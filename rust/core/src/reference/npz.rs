//! A minimal reader and writer of NumPy `.npz` archives (stored or deflated `.npy` members,
//! little-endian numeric dtypes and unicode scalars), enough for the trajectory format.

use crate::error::{Result, VividexError};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

/// One array: shape and values converted to f64 (numeric) or a string (unicode).
#[derive(Clone, Debug, PartialEq)]
pub enum NpyArray {
    Numeric { dtype: String, shape: Vec<usize>, data: Vec<f64> },
    Str(String),
}

impl NpyArray {
    /// Shape (empty for scalars and strings).
    pub fn shape(&self) -> &[usize] {
        match self {
            NpyArray::Numeric { shape, .. } => shape,
            NpyArray::Str(_) => &[],
        }
    }
}

fn parse_header(path: &Path, key: &str, header: &str) -> Result<(String, bool, Vec<usize>)> {
    let bad = |m: &str| VividexError::format(path, format!("key '{key}': {m}"));
    let field = |name: &str| -> Result<String> {
        let start = header.find(&format!("'{name}'")).ok_or_else(|| bad("npy header lacks a field"))?;
        let rest = &header[start + name.len() + 2..];
        let rest = rest.trim_start().strip_prefix(':').ok_or_else(|| bad("bad npy header"))?.trim_start();
        Ok(rest.to_string())
    };
    let descr = field("descr")?;
    let descr = descr.trim_start_matches('\'');
    let descr = descr[..descr.find('\'').ok_or_else(|| bad("bad descr"))?].to_string();
    let fortran = field("fortran_order")?.starts_with("True");
    let shape_s = field("shape")?;
    let inner = &shape_s[1..shape_s.find(')').ok_or_else(|| bad("bad shape"))?];
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad("bad shape")))
        .collect::<Result<Vec<_>>>()?;
    Ok((descr, fortran, shape))
}

fn parse_npy(path: &Path, key: &str, bytes: &[u8]) -> Result<NpyArray> {
    let bad = |m: String| VividexError::format(path, format!("key '{key}': {m}"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not an .npy member".into()));
    }
    let major = bytes[6];
    let (hlen, off) = if major == 1 {
        (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
    } else {
        (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
    };
    let header = std::str::from_utf8(&bytes[off..off + hlen]).map_err(|_| bad("bad header".into()))?;
    let (descr, fortran, shape) = parse_header(path, key, header)?;
    if fortran {
        return Err(bad("fortran-order arrays are not supported".into()));
    }
    let body = &bytes[off + hlen..];
    let count: usize = shape.iter().product();
    if let Some(width) = descr.strip_prefix("<U") {
        let w: usize = width.parse().map_err(|_| bad(format!("bad dtype {descr}")))?;
        let chars: String = body
            .chunks_exact(4)
            .take(w)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .filter(|&c| c != 0)
            .filter_map(char::from_u32)
            .collect();
        return Ok(NpyArray::Str(chars));
    }
    let size = match descr.as_str() {
        "<f4" | "<i4" | "<u4" => 4,
        "<f8" | "<i8" | "<u8" => 8,
        "|b1" | "|u1" | "|i1" => 1,
        other => return Err(bad(format!("unsupported dtype {other}"))),
    };
    if body.len() < count * size {
        return Err(bad(format!("truncated data: {} bytes for {count} values", body.len())));
    }
    let data: Vec<f64> = body[..count * size]
        .chunks_exact(size)
        .map(|c| match descr.as_str() {
            "<f4" => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            "<f8" => f64::from_le_bytes(c.try_into().unwrap()),
            "<i4" => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            "<u4" => u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            "<i8" => i64::from_le_bytes(c.try_into().unwrap()) as f64,
            "<u8" => u64::from_le_bytes(c.try_into().unwrap()) as f64,
            "|i1" => c[0] as i8 as f64,
            _ => c[0] as f64,
        })
        .collect();
    Ok(NpyArray::Numeric { dtype: descr, shape, data })
}

/// Reads every member of an `.npz` file.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, NpyArray>> {
    let file = std::fs::File::open(path).map_err(|e| VividexError::io(path, format!("cannot open trajectory: {e}")))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| VividexError::format(path, format!("not an npz archive: {e}")))?;
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut member = zip.by_index(i).map_err(|e| VividexError::format(path, format!("bad zip member: {e}")))?;
        let name = member.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::new();
        member.read_to_end(&mut bytes).map_err(|e| VividexError::format(path, format!("key '{name}': {e}")))?;
        let arr = parse_npy(path, &name, &bytes)?;
        out.insert(name, arr);
    }
    Ok(out)
}

fn npy_bytes(arr: &NpyArray) -> Vec<u8> {
    let (descr, shape, body): (String, Vec<usize>, Vec<u8>) = match arr {
        NpyArray::Numeric { dtype, shape, data } => {
            let body = match dtype.as_str() {
                "<f4" => data.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect(),
                "<i8" => data.iter().flat_map(|x| (*x as i64).to_le_bytes()).collect(),
                _ => data.iter().flat_map(|x| x.to_le_bytes()).collect(),
            };
            let dtype = if dtype == "<f4" || dtype == "<i8" { dtype.clone() } else { "<f8".into() };
            (dtype, shape.clone(), body)
        }
        NpyArray::Str(s) => {
            let n = s.chars().count().max(1);
            let mut body: Vec<u8> = s.chars().flat_map(|c| (c as u32).to_le_bytes()).collect();
            body.resize(n * 4, 0);
            (format!("<U{n}"), vec![], body)
        }
    };
    let shape_s = match shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    let total = 10 + header.len() + 1;
    let pad = (64 - total % 64) % 64;
    header.push_str(&" ".repeat(pad));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&body);
    out
}

/// Writes arrays as an uncompressed `.npz` (as `numpy.savez`), atomically (temp file + rename).
pub fn write_npz(path: &Path, arrays: &BTreeMap<String, NpyArray>) -> Result<()> {
    let tmp = path.with_extension("npz.tmp");
    {
        let file = std::fs::File::create(&tmp).map_err(|e| VividexError::io(&tmp, format!("cannot write: {e}")))?;
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for (k, v) in arrays {
            zip.start_file(format!("{k}.npy"), opts).map_err(|e| VividexError::io(&tmp, e.to_string()))?;
            zip.write_all(&npy_bytes(v)).map_err(|e| VividexError::io(&tmp, e.to_string()))?;
        }
        zip.finish().map_err(|e| VividexError::io(&tmp, e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| VividexError::io(path, e.to_string()))
}
