//! The learned prior f_NN(image, action) of spec §9 (tch). Not implemented yet: see issue 6.
