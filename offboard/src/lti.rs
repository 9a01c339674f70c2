//! LTI toolkit (owned by the analysis work).
