//! Named arrays in safetensors files with string metadata, written atomically, read with
//! errors that name the file and the problem.

use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cannot read {path}: {cause}")]
    Read { path: String, cause: std::io::Error },
    #[error("cannot write {path}: {cause}")]
    Write { path: String, cause: std::io::Error },
    #[error("{path} is not a valid safetensors file (corrupt or truncated?): {detail}")]
    Corrupt { path: String, detail: String },
    #[error("{path} has no tensor `{name}`")]
    Missing { path: String, name: String },
    #[error("{path}: tensor `{name}` has dtype {got} and shape {shape:?}, expected {expected}")]
    Mismatch { path: String, name: String, got: String, shape: Vec<usize>, expected: String },
    #[error("{path}: metadata `{key}` is missing or invalid")]
    Metadata { path: String, key: String },
}

/// An array to be written.
pub enum Array<'a> {
    F32(&'a [f32], Vec<usize>),
    U8(&'a [u8], Vec<usize>),
    I64(&'a [i64], Vec<usize>),
}

/// Writes arrays and metadata to `path` (temp file + rename).
pub fn write(path: &Path, arrays: Vec<(String, Array<'_>)>, metadata: HashMap<String, String>) -> Result<(), StoreError> {
    let mut owned: Vec<(String, Vec<u8>, Dtype, Vec<usize>)> = Vec::new();
    for (name, a) in arrays {
        let (bytes, dtype, shape) = match a {
            Array::F32(v, s) => (v.iter().flat_map(|x| x.to_le_bytes()).collect(), Dtype::F32, s),
            Array::U8(v, s) => (v.to_vec(), Dtype::U8, s),
            Array::I64(v, s) => (v.iter().flat_map(|x| x.to_le_bytes()).collect(), Dtype::I64, s),
        };
        owned.push((name, bytes, dtype, shape));
    }
    let views: Vec<(String, TensorView<'_>)> = owned
        .iter()
        .map(|(n, b, d, s)| TensorView::new(*d, s.clone(), b).map(|v| (n.clone(), v)))
        .collect::<Result<_, _>>()
        .map_err(|e| StoreError::Corrupt { path: path.display().to_string(), detail: e.to_string() })?;
    let bytes = safetensors::serialize(views, Some(metadata))
        .map_err(|e| StoreError::Corrupt { path: path.display().to_string(), detail: e.to_string() })?;
    let bytes = sorted_metadata(bytes).map_err(|detail| StoreError::Corrupt { path: path.display().to_string(), detail })?;
    crate::fsutil::write_atomic(path, bytes).map_err(|cause| StoreError::Write { path: path.display().to_string(), cause })
}

/// safetensors writes the metadata map in `HashMap` order, which changes from run to run; the
/// header rewritten with the metadata keys sorted makes the same arrays and metadata the same
/// bytes. The header keeps its length (same compact JSON, padded to 8 bytes as before), so the
/// data offsets stay valid.
fn sorted_metadata(bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    let n = bytes.get(..8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize).ok_or("no header length")?;
    let head = bytes.get(8..8 + n).ok_or("header longer than the file")?;
    let mut header: serde_json::Value = serde_json::from_slice(head).map_err(|e| e.to_string())?;
    if let Some(meta) = header.get_mut("__metadata__") {
        let sorted: std::collections::BTreeMap<String, serde_json::Value> =
            serde_json::from_value(meta.take()).map_err(|e: serde_json::Error| e.to_string())?;
        *meta = serde_json::to_value(sorted).map_err(|e| e.to_string())?;
    }
    let mut text = serde_json::to_vec(&header).map_err(|e| e.to_string())?;
    text.resize(n.max(text.len().next_multiple_of(8)), b' ');
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

/// A loaded file: its bytes, parsed on access.
pub struct Loaded {
    path: String,
    bytes: Vec<u8>,
}

impl Loaded {
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        let bytes = std::fs::read(path).map_err(|cause| StoreError::Read { path: path.display().to_string(), cause })?;
        let l = Loaded { path: path.display().to_string(), bytes };
        l.parsed()?;
        Ok(l)
    }

    fn parsed(&self) -> Result<SafeTensors<'_>, StoreError> {
        SafeTensors::deserialize(&self.bytes).map_err(|e| StoreError::Corrupt { path: self.path.clone(), detail: e.to_string() })
    }

    pub fn path(&self) -> &str {
        &self.path
    }

    pub fn metadata(&self) -> Result<HashMap<String, String>, StoreError> {
        let (_, meta) =
            SafeTensors::read_metadata(&self.bytes).map_err(|e| StoreError::Corrupt { path: self.path.clone(), detail: e.to_string() })?;
        Ok(meta.metadata().clone().unwrap_or_default())
    }

    pub fn meta(&self, key: &str) -> Result<String, StoreError> {
        self.metadata()?.get(key).cloned().ok_or_else(|| StoreError::Metadata { path: self.path.clone(), key: key.into() })
    }

    fn view(&self, name: &str, dtype: Dtype) -> Result<(Vec<u8>, Vec<usize>), StoreError> {
        let st = self.parsed()?;
        let v = st.tensor(name).map_err(|_| StoreError::Missing { path: self.path.clone(), name: name.into() })?;
        if v.dtype() != dtype {
            return Err(StoreError::Mismatch {
                path: self.path.clone(),
                name: name.into(),
                got: format!("{:?}", v.dtype()),
                shape: v.shape().to_vec(),
                expected: format!("{dtype:?}"),
            });
        }
        Ok((v.data().to_vec(), v.shape().to_vec()))
    }

    /// The names of the file's tensors, sorted.
    pub fn names(&self) -> Result<Vec<String>, StoreError> {
        let mut v: Vec<String> = self.parsed()?.names().into_iter().map(String::from).collect();
        v.sort();
        Ok(v)
    }

    /// Whether the file holds a tensor of this name (for optional arrays).
    pub fn has(&self, name: &str) -> Result<bool, StoreError> {
        Ok(self.parsed()?.names().contains(&name))
    }

    pub fn f32(&self, name: &str) -> Result<(Vec<f32>, Vec<usize>), StoreError> {
        let (b, s) = self.view(name, Dtype::F32)?;
        Ok((b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(), s))
    }

    pub fn u8(&self, name: &str) -> Result<(Vec<u8>, Vec<usize>), StoreError> {
        self.view(name, Dtype::U8)
    }

    pub fn i64(&self, name: &str) -> Result<(Vec<i64>, Vec<usize>), StoreError> {
        let (b, s) = self.view(name, Dtype::I64)?;
        Ok((b.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect(), s))
    }

    /// Checks a tensor's shape.
    pub fn expect_shape(&self, name: &str, shape: &[usize], got: &[usize], dtype: &str) -> Result<(), StoreError> {
        if shape != got {
            return Err(StoreError::Mismatch {
                path: self.path.clone(),
                name: name.into(),
                got: dtype.into(),
                shape: got.to_vec(),
                expected: format!("{dtype} {shape:?}"),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same arrays and metadata give the same bytes (metadata keys sorted), and the file
    /// reads back.
    #[test]
    fn writes_are_byte_identical_and_read_back() {
        let dir = std::env::temp_dir().join(format!("articulate-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let values = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let meta: HashMap<String, String> = (0..40).map(|i| (format!("key{i}"), format!("value {i}"))).collect();
        let write = |name: &str| {
            let path = dir.join(name);
            write(&path, vec![("w".into(), Array::F32(&values, vec![2, 3])), ("b".into(), Array::I64(&[7, 8], vec![2]))], meta.clone())
                .unwrap();
            std::fs::read(&path).unwrap()
        };
        let (a, b) = (write("a.safetensors"), write("b.safetensors"));
        assert_eq!(a, b);
        let file = Loaded::open(&dir.join("a.safetensors")).unwrap();
        assert_eq!(file.metadata().unwrap(), meta);
        assert_eq!(file.f32("w").unwrap(), (values.to_vec(), vec![2, 3]));
        assert_eq!(file.i64("b").unwrap(), (vec![7, 8], vec![2]));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
