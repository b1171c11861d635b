//! Data collection, evaluation and the paper's protocol. Not implemented yet: see issue 7.
