//! A pickle reader that treats the program as data: the opcodes `torch.save` writes (protocol 2,
//! and the protocol 3-5 ones a newer Python may add), run on a stack machine that builds
//! [`Value`]s and never imports or calls anything.
//!
//! Classes are data: `NEWOBJ` and `copyreg._reconstructor` make an [`Object`] of whatever class
//! the program names, and `BUILD` stores its state (what `__setstate__` would receive). A function
//! the program calls (`REDUCE`) must be one the [`Host`] or this module knows how to build as data
//! (`collections.OrderedDict`, `builtins.set`, torch's tensor rebuilders, ...); any other is
//! [`super::TorchError::UnknownGlobal`]. Persistent ids (torch's storages) go to the host.

mod builtins;
mod machine;
mod value;

pub use machine::load;
pub use value::{Global, Object, Shared, Value};

/// What the program needs from outside the machine: torch's storages and the functions whose
/// results it can build as data.
pub trait Host {
    /// The value of a persistent id (`BINPERSID`).
    fn persistent_load(&mut self, pid: Value) -> Result<Value, String>;
    /// The result of calling `callable(*args)`, or None if the host does not know `callable`.
    fn call(&mut self, callable: &Global, args: &[Value]) -> Option<Result<Value, String>>;
}
