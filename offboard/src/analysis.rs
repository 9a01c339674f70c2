//! NI / passivity checks, loci, beta* (owned by the analysis work).
