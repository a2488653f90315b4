//! safetensors storage: tensors `<layer>.weight` / `<layer>.bias` in F32 (little-endian), the config as JSON in
//! the metadata under `config`.

use crate::config::{FcnConfig, LAYERS};
use crate::error::{Error, Result};
use crate::model::{Fcn, LayerParams, param_shapes};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::HashMap;
use std::path::Path;

/// Metadata key holding the JSON config.
pub const CONFIG_KEY: &str = "config";

fn to_le(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn read_f32(st: &SafeTensors<'_>, name: String, expected: Vec<usize>) -> Result<Vec<f32>> {
    let t = st
        .tensor(&name)
        .map_err(|_| Error::MissingTensor(name.clone()))?;
    if t.dtype() != Dtype::F32 || t.shape() != expected.as_slice() {
        return Err(Error::TensorShape {
            name,
            expected,
            got: t.shape().to_vec(),
            dtype: format!("{:?}", t.dtype()),
        });
    }
    Ok(t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

impl Fcn {
    /// Serializes to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = LAYERS
            .iter()
            .zip(self.layers())
            .flat_map(|(&id, l)| {
                let (w, b) = param_shapes(self.config(), id);
                [
                    (
                        format!("{}.weight", id.name()),
                        w.to_vec(),
                        to_le(&l.weight),
                    ),
                    (format!("{}.bias", id.name()), vec![b], to_le(&l.bias)),
                ]
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(n, s, d)| Ok((n.as_str(), TensorView::new(Dtype::F32, s.clone(), d)?)))
            .collect::<Result<Vec<_>>>()?;
        let json =
            serde_json::to_string(self.config()).map_err(|e| Error::Metadata(e.to_string()))?;
        let meta = HashMap::from([(CONFIG_KEY.to_string(), json)]);
        Ok(safetensors::serialize(views, Some(meta))?)
    }

    /// Parses safetensors bytes: the config from the metadata, then every tensor the config implies, checked
    /// by name, dtype and shape; a tensor the config does not know is an error too.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes)?;
        let (_, meta) = SafeTensors::read_metadata(bytes)?;
        let json = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(CONFIG_KEY))
            .ok_or_else(|| Error::Metadata(format!("no `{CONFIG_KEY}` entry")))?;
        let config: FcnConfig =
            serde_json::from_str(json).map_err(|e| Error::Metadata(e.to_string()))?;
        config.validate()?;
        let mut known = Vec::new();
        let mut layers = Vec::new();
        for &id in &LAYERS {
            let (w, b) = param_shapes(&config, id);
            let (wn, bn) = (
                format!("{}.weight", id.name()),
                format!("{}.bias", id.name()),
            );
            known.push(wn.clone());
            known.push(bn.clone());
            let weight = read_f32(&st, wn, w.to_vec())?;
            let bias = read_f32(&st, bn, vec![b])?;
            layers.push(LayerParams { weight, bias });
        }
        let mut names = st.names();
        names.sort_unstable();
        if let Some(extra) = names.iter().find(|n| !known.iter().any(|k| k == *n)) {
            return Err(Error::UnexpectedTensor((*extra).to_string()));
        }
        Fcn::from_params(config, layers)
    }

    /// Writes the model to a safetensors file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_bytes()?).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a model from a safetensors file (see [`Fcn::from_bytes`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConvSpec;

    fn small() -> FcnConfig {
        let mut c = FcnConfig::default();
        c.conv1 = ConvSpec {
            out_channels: 3,
            ..c.conv1
        };
        c
    }

    #[test]
    fn round_trip_bytes_and_file() {
        let m = Fcn::init(small(), 3).unwrap();
        let bytes = m.to_bytes().unwrap();
        assert_eq!(Fcn::from_bytes(&bytes).unwrap(), m);
        let path =
            std::env::temp_dir().join(format!("velofcn-fcn-io-{}.safetensors", std::process::id()));
        m.save(&path).unwrap();
        assert_eq!(Fcn::load(&path).unwrap(), m);
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(Fcn::load(&path), Err(Error::Io { .. })));
    }

    #[test]
    fn truncated_and_corrupt_files_are_errors() {
        let bytes = Fcn::init(small(), 3).unwrap().to_bytes().unwrap();
        for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
            assert!(
                matches!(Fcn::from_bytes(&bytes[..cut]), Err(Error::Safetensors(_))),
                "cut {cut}"
            );
        }
        let mut bad = bytes.clone();
        bad[9] = b'#';
        assert!(Fcn::from_bytes(&bad).is_err());
    }

    #[test]
    fn mismatched_tensors_are_named() {
        let m = Fcn::init(small(), 3).unwrap();
        // conv2.weight with 5 input channels where the config says 3.
        let bytes = {
            let good = m.to_bytes().unwrap();
            let st = SafeTensors::deserialize(&good).unwrap();
            let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = st
                .tensors()
                .into_iter()
                .map(|(n, t)| (n, t.shape().to_vec(), t.data().to_vec()))
                .collect();
            let c2 = tensors.iter_mut().find(|t| t.0 == "conv2.weight").unwrap();
            c2.1[1] = 5;
            c2.2 = vec![0; c2.1.iter().product::<usize>() * 4];
            tensors.push(("extra".into(), vec![1], vec![0; 4]));
            let meta = HashMap::from([(
                CONFIG_KEY.to_string(),
                serde_json::to_string(m.config()).unwrap(),
            )]);
            let views: Vec<_> = tensors
                .iter()
                .map(|(n, s, d)| {
                    (
                        n.clone(),
                        TensorView::new(Dtype::F32, s.clone(), d).unwrap(),
                    )
                })
                .collect();
            safetensors::serialize(views, Some(meta)).unwrap()
        };
        let err = Fcn::from_bytes(&bytes).unwrap_err();
        assert!(
            matches!(&err, Error::TensorShape { name, .. } if name == "conv2.weight"),
            "{err}"
        );
        // Missing tensor and unexpected tensor.
        let good = m.to_bytes().unwrap();
        let st = SafeTensors::deserialize(&good).unwrap();
        let meta = HashMap::from([(
            CONFIG_KEY.to_string(),
            serde_json::to_string(m.config()).unwrap(),
        )]);
        let keep: Vec<_> = st
            .tensors()
            .into_iter()
            .filter(|(n, _)| n != "deconv6b.bias")
            .collect();
        let missing = safetensors::serialize(keep, Some(meta.clone())).unwrap();
        assert!(
            matches!(Fcn::from_bytes(&missing), Err(Error::MissingTensor(n)) if n == "deconv6b.bias")
        );
        let mut all = st.tensors();
        let extra_data = [0u8; 4];
        all.push((
            "zzz".into(),
            TensorView::new(Dtype::F32, vec![1], &extra_data).unwrap(),
        ));
        let extra = safetensors::serialize(all, Some(meta)).unwrap();
        assert!(matches!(Fcn::from_bytes(&extra), Err(Error::UnexpectedTensor(n)) if n == "zzz"));
        let no_meta = safetensors::serialize(st.tensors(), None).unwrap();
        assert!(matches!(Fcn::from_bytes(&no_meta), Err(Error::Metadata(_))));
    }
}
