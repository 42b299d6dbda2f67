//! Which body model the fit route uses. The apps take the shipped one, built into the binary
//! ([`EMBEDDED_BODY_MODEL`], `assets/weights/npt-body.safetensors`, written by `cargo xtask
//! body-model`), so an installed `npt transfer` fits bodies without the body kit; a named file
//! or `$NPT_BODY_MODEL` replaces it, and commands that read the kit anyway (`npt eval`) build the
//! model from it ([`crate::fit_route::body_model`]).

use crate::weights::{embedded, EMBEDDED_BODY_MODEL};
use npt_body::{BodyModel, Kit, KitError, ModelError, ModelFileError};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

#[derive(Debug, thiserror::Error)]
pub enum BodyModelError {
    #[error("cannot read body model {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not a valid body model file")]
    File {
        path: PathBuf,
        #[source]
        source: ModelFileError,
    },
    #[error("cannot load body kit {path}")]
    Kit {
        path: PathBuf,
        #[source]
        source: KitError,
    },
    #[error("cannot build the body model from the body kit {path}")]
    Build {
        path: PathBuf,
        #[source]
        source: ModelError,
    },
}

/// Where the fit route's body model comes from.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum BodyModelSource {
    /// No body model: the fit route is left out (`auto` takes vertex order for two bodies of one
    /// template).
    #[default]
    None,
    /// The body-model file at this path, or the built-in copy that `embedded:npt-body.safetensors`
    /// names ([`resolve_body_model`] gives the default).
    File(PathBuf),
    /// Built from this body kit ([`crate::fit_route::body_model`]), as `npt eval` does.
    Kit(PathBuf),
}

impl BodyModelSource {
    /// The built-in model.
    pub fn embedded() -> Self {
        Self::File(EMBEDDED_BODY_MODEL.path())
    }

    /// The model, or `None` for [`BodyModelSource::None`].
    pub fn load(&self) -> Result<Option<Arc<BodyModel>>, BodyModelError> {
        match self {
            Self::None => Ok(None),
            Self::File(path) => load_body_model(path).map(Some),
            Self::Kit(path) => {
                let kit = Kit::load(path).map_err(|source| BodyModelError::Kit {
                    path: path.clone(),
                    source,
                })?;
                let model =
                    crate::fit_route::body_model(&kit).map_err(|source| BodyModelError::Build {
                        path: path.clone(),
                        source,
                    })?;
                Ok(Some(Arc::new(model)))
            }
        }
    }
}

/// The body-model file to load: `explicit`, else `$NPT_BODY_MODEL`, else the built-in copy
/// (`embedded:npt-body.safetensors`), as the weights are chosen.
pub fn resolve_body_model(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    match std::env::var_os("NPT_BODY_MODEL").filter(|p| !p.is_empty()) {
        Some(p) => PathBuf::from(p),
        None => EMBEDDED_BODY_MODEL.path(),
    }
}

/// Reads the body model at `path`: the built-in copy it names (parsed once per process and
/// shared), or the file.
pub fn load_body_model(path: &Path) -> Result<Arc<BodyModel>, BodyModelError> {
    let invalid = |source| BodyModelError::File {
        path: path.to_path_buf(),
        source,
    };
    match embedded(path) {
        Some(e) if e.name == EMBEDDED_BODY_MODEL.name => {
            static MODEL: OnceLock<Arc<BodyModel>> = OnceLock::new();
            if let Some(m) = MODEL.get() {
                return Ok(m.clone());
            }
            let model = Arc::new(BodyModel::from_safetensors(e.bytes).map_err(invalid)?);
            Ok(MODEL.get_or_init(|| model).clone())
        }
        // Another built-in file (a network's weights): refused by the format check.
        Some(e) => Ok(Arc::new(
            BodyModel::from_safetensors(e.bytes).map_err(invalid)?,
        )),
        None => {
            let bytes = std::fs::read(path).map_err(|source| BodyModelError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            Ok(Arc::new(
                BodyModel::from_safetensors(&bytes).map_err(invalid)?,
            ))
        }
    }
}
