//! ROS 2 bags (MCAP with CDR-serialised messages), as robots record thermal cameras and radars.
//! So far the CDR codec ([`cdr`]); the message types, the MCAP reading and writing and the
//! pairing of a bag's topics come next (issue 12).

pub mod cdr;
