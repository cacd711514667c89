//! OGBench's dataset files (`NAME.npz`, `NAME-val.npz`): NumPy arrays in a zip archive, read
//! into the same [`D4rlFile`] every command uses, so `--dataset x.npz` trains on OGBench's own
//! data directly.
//!
//! The layout is OGBench's (seohongpark/ogbench `ogbench/utils.py` `load_dataset` and
//! `data_gen_scripts/generate_locomaze.py`): `observations` (N, D), `actions` (N, A) and
//! `terminals` (N,), which is 1 on the last row of each collection episode, optionally `qpos`,
//! `qvel` and `button_states`. OGBench's loader pairs each row with the next and drops the rows
//! flagged `terminals`; tempdata's D4RL rule does the same with those rows flagged `timeouts`, so
//! OGBench's `terminals` become this file's `timeouts`, and its reward terminals stay false (the
//! datasets are reward-free).

use std::fs;
use std::io::Read;
use std::path::Path;

use super::d4rl::{D4rlFile, ExtraArray, ExtraValues};
use super::error::DataError;
use super::Matrix;

/// The zip archive signature a `.npz` file starts with.
const ZIP_SIGNATURE: [u8; 4] = *b"PK\x03\x04";

/// Whether the file at `path` is a zip archive (an `.npz`), judged by its first bytes.
pub fn is_npz(path: &Path) -> bool {
    let mut head = [0u8; 4];
    fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| head == ZIP_SIGNATURE)
}

/// One array of the archive, as f64 values in C order, with its shape and NumPy dtype.
struct Array {
    shape: Vec<usize>,
    dtype: String,
    values: Vec<f64>,
}

/// Reads an OGBench `.npz` dataset.
pub fn read_ogbench(path: &Path) -> Result<D4rlFile, DataError> {
    let bad = |why: String| DataError::Npz {
        path: path.to_path_buf(),
        why,
    };
    let file = fs::File::open(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| bad(format!("not a readable zip archive: {e}")))?;
    let mut read = |key: &str| -> Result<Option<Array>, DataError> {
        let member = format!("{key}.npy");
        let mut entry = match zip.by_name(&member) {
            Ok(e) => e,
            Err(zip::result::ZipError::FileNotFound) => return Ok(None),
            Err(e) => return Err(bad(format!("{member}: {e}"))),
        };
        let mut bytes = Vec::new();
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| bad(format!("{member}: {e}")))?;
        decode(&bytes)
            .map(Some)
            .map_err(|why| bad(format!("{member}: {why}")))
    };
    let need = |a: Option<Array>, key: &str| {
        a.ok_or_else(|| DataError::NpzMissing {
            path: path.to_path_buf(),
            key: key.into(),
        })
    };
    let observations = need(read("observations")?, "observations")?;
    let actions = need(read("actions")?, "actions")?;
    let terminals = need(read("terminals")?, "terminals")?;
    let (qpos, qvel, buttons) = (read("qpos")?, read("qvel")?, read("button_states")?);

    let rows = *observations.shape.first().unwrap_or(&0);
    let matrix = |a: Array, key: &str| -> Result<Matrix, DataError> {
        if a.shape.len() != 2 {
            return Err(DataError::Shape {
                path: path.to_path_buf(),
                key: key.into(),
                shape: a.shape,
                expected: if key == "observations" && a.dtype.contains('u') {
                    "(rows, dims): image observations (OGBench's visual datasets) are not read yet"
                        .into()
                } else {
                    "(rows, dims)".into()
                },
            });
        }
        if a.shape[0] != rows {
            return Err(DataError::LengthMismatch {
                path: path.to_path_buf(),
                key: key.into(),
                len: a.shape[0],
                expected: rows,
            });
        }
        if let Some((i, v)) = a.values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(DataError::NonFinite {
                path: path.to_path_buf(),
                key: key.into(),
                row: i / a.shape[1].max(1),
                col: i % a.shape[1].max(1),
                value: *v,
            });
        }
        Ok(Matrix::new(
            a.shape[0],
            a.shape[1],
            a.values.iter().map(|&v| v as f32).collect(),
        ))
    };
    if terminals.shape != [rows] {
        return Err(DataError::Shape {
            path: path.to_path_buf(),
            key: "terminals".into(),
            shape: terminals.shape,
            expected: format!("({rows},), one flag per row"),
        });
    }
    if rows == 0 {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
        });
    }
    let ends: Vec<bool> = terminals.values.iter().map(|&t| t != 0.0).collect();
    let extra = match buttons {
        Some(b) => vec![ExtraArray {
            key: "button_states".into(),
            shape: b.shape,
            values: ExtraValues::F64(b.values),
        }],
        None => Vec::new(),
    };
    let file = D4rlFile {
        observations: matrix(observations, "observations")?,
        actions: matrix(actions, "actions")?,
        rewards: vec![0.0; rows],
        terminals: vec![false; rows],
        timeouts: Some(ends),
        goals: None,
        qpos: qpos.map(|a| matrix(a, "qpos")).transpose()?,
        qvel: qvel.map(|a| matrix(a, "qvel")).transpose()?,
        extra,
        ..Default::default()
    };
    file.check_consistent().map_err(bad)?;
    Ok(file)
}

/// Decodes one `.npy` member: little-endian floats, integers and booleans in C order.
fn decode(bytes: &[u8]) -> Result<Array, String> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| format!("not a NumPy array: {e}"))?;
    if npy.order() == npyz::Order::Fortran {
        return Err("stored in Fortran order; OGBench's files are C order".into());
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let dtype = match npy.dtype() {
        npyz::DType::Plain(ts) => ts.to_string(),
        other => {
            return Err(format!(
                "dtype {} is a structured type, not a plain array",
                other.descr()
            ))
        }
    };
    let err = |e: std::io::Error| format!("{dtype}: {e}");
    let values: Vec<f64> = match dtype.as_str() {
        "<f4" => npy
            .into_vec::<f32>()
            .map_err(err)?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<f8" => npy.into_vec::<f64>().map_err(err)?,
        "|b1" => npy
            .into_vec::<bool>()
            .map_err(err)?
            .into_iter()
            .map(|b| f64::from(u8::from(b)))
            .collect(),
        "|u1" => npy
            .into_vec::<u8>()
            .map_err(err)?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<i4" => npy
            .into_vec::<i32>()
            .map_err(err)?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<i8" => npy
            .into_vec::<i64>()
            .map_err(err)?
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        other => {
            return Err(format!(
                "dtype {other} is not one tempdata reads (<f4, <f8, |b1, |u1, <i4, <i8)"
            ))
        }
    };
    Ok(Array {
        shape,
        dtype,
        values,
    })
}
