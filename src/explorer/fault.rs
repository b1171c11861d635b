//! What went wrong, as the explorer shows it until the user dismisses it: one variant per part
//! that can fail, each keeping its typed cause (shared, since the panel draws it every frame).
//! Messages include their cause, so no variant also chains it (`anyhow` would print it twice).

use crate::agent::AgentError;
use crate::prior::PriorError;
use crate::sim::SimError;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, Clone, thiserror::Error)]
pub enum Fault {
    #[error("{} {}: {cause}{}", .stage.what(), .path.display(), .stage.hint())]
    Prior { stage: PriorStage, path: PathBuf, cause: Arc<PriorError> },
    #[error("the episode stopped: {0}")]
    Episode(Arc<AgentError>),
    #[error("the interaction stopped: {0}")]
    Sim(Arc<SimError>),
    #[error("cannot rebuild the GP for the maps: {0}")]
    Maps(Arc<AgentError>),
    #[error("{agent} comparison: {cause}")]
    Comparison { agent: &'static str, cause: Arc<AgentError> },
    #[error("true reward map: {0}")]
    TrueMap(Arc<SimError>),
    #[error(transparent)]
    Record(Arc<super::record::RecordError>),
    #[error("cannot create screenshots/: {0}")]
    Screenshots(Arc<std::io::Error>),
    #[error("capturing the context image: {0}")]
    Capture(Arc<crate::render::RenderError>),
    #[error(transparent)]
    Continual(Arc<super::continual::ContinualFault>),
}

/// Which prior failed, and where.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PriorStage {
    Load,
    Encode,
    LoadB,
    EncodeB,
}

impl PriorStage {
    fn what(self) -> &'static str {
        match self {
            PriorStage::Load => "loading the prior",
            PriorStage::Encode => "encoding the context image with",
            PriorStage::LoadB => "loading prior B",
            PriorStage::EncodeB => "encoding the context image with prior B",
        }
    }

    fn hint(self) -> &'static str {
        match self {
            PriorStage::Load => " — train one with `articulate train`, or pick another agent",
            _ => "",
        }
    }
}

impl From<AgentError> for Fault {
    fn from(e: AgentError) -> Self {
        Fault::Episode(Arc::new(e))
    }
}

impl From<SimError> for Fault {
    fn from(e: SimError) -> Self {
        Fault::Sim(Arc::new(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_part_the_file_and_the_cause() {
        let cause = Arc::new(PriorError::NoCuda);
        let f = Fault::Prior { stage: PriorStage::Load, path: "x.safetensors".into(), cause };
        let text = f.to_string();
        assert!(text.starts_with("loading the prior x.safetensors: training.device") && text.ends_with("pick another agent"), "{text}");
        let e: &dyn std::error::Error = &f;
        assert!(e.source().is_none(), "the message holds the cause: an error chain would print it twice");
        let f: Fault = AgentError::NeedsPrior("cpp").into();
        assert_eq!(f.to_string(), "the episode stopped: the cpp agent needs a prior network (--prior FILE)");
    }
}
