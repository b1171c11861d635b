//! Agents on one step API (Random, GP-UCB, CPP, NN-only). Not implemented yet: see issue 7.
