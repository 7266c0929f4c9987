//! The values a pickle program builds: Python's scalars and containers, the names it refers to,
//! and instances of classes kept as data.

use std::cell::RefCell;
use std::rc::Rc;

/// A value shared between the stack, the memo and the containers holding it.
pub type Shared<T> = Rc<RefCell<T>>;

/// One Python value as the program builds it.
#[derive(Clone, Debug)]
pub enum Value {
    /// Python's `None`.
    None,
    /// A `bool`.
    Bool(bool),
    /// An `int` that fits 64 bits.
    Int(i64),
    /// An integer wider than 64 bits (`LONG1`/`LONG4`): its little-endian two's complement bytes.
    BigInt(Rc<[u8]>),
    /// A `float`.
    Float(f64),
    /// A `str` (Python 2 byte strings are read as text too).
    Str(Rc<str>),
    /// A `bytes` or `bytearray`.
    Bytes(Rc<[u8]>),
    /// A `tuple`.
    Tuple(Rc<[Value]>),
    /// A `list`.
    List(Shared<Vec<Value>>),
    /// A `dict` or `OrderedDict`, in insertion order.
    Dict(Shared<Vec<(Value, Value)>>),
    /// A `set` or `frozenset`, in insertion order.
    Set(Shared<Vec<Value>>),
    /// A name the program refers to, such as a class or a constant (`torch.float16`).
    Global(Rc<Global>),
    /// An instance of a class: its constructor arguments and the state `BUILD` gave it.
    Object(Shared<Object>),
    /// Something the [`super::Host`] built (a storage, a tensor), opaque to the machine.
    Host(Rc<dyn std::any::Any>),
}

/// `module.name`, as `GLOBAL` or `STACK_GLOBAL` names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Global {
    /// The module, e.g. `torch._utils`.
    pub module: String,
    /// The name within the module, e.g. `_rebuild_tensor_v2`.
    pub name: String,
}

impl Global {
    /// Whether this is `module.name` (Python 2's `__builtin__` is read as `builtins`).
    pub fn is(&self, module: &str, name: &str) -> bool {
        let m = if self.module == "__builtin__" { "builtins" } else { self.module.as_str() };
        m == module && self.name == name
    }
}

impl std::fmt::Display for Global {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.module, self.name)
    }
}

/// An instance of a class the reader does not model.
#[derive(Debug)]
pub struct Object {
    /// The class it is an instance of (for numpy values, the function that rebuilds them).
    pub class: Rc<Global>,
    /// The arguments the program constructed it with (`NEWOBJ`'s or `REDUCE`'s tuple; keyword
    /// arguments are dropped).
    pub args: Vec<Value>,
    /// What `BUILD` set: for a `torch.nn.Module`, its `__dict__`.
    pub state: Option<Value>,
}

impl Value {
    /// The text of a `str`; `None` for any other kind.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The value of an `int` or `bool` (as 0 or 1); `None` for any other kind, a wide integer
    /// included.
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            _ => None,
        }
    }

    /// The value of a `float` or `int` as `f64`; `None` for any other kind.
    pub fn as_float(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The items of a tuple or list.
    pub fn items(&self) -> Option<Vec<Value>> {
        match self {
            Value::Tuple(t) => Some(t.to_vec()),
            Value::List(l) => Some(l.borrow().clone()),
            _ => None,
        }
    }

    /// The value under string key `key` of a dict, or of an object's state dict.
    pub fn get(&self, key: &str) -> Option<Value> {
        match self {
            Value::Dict(d) => d.borrow().iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v.clone()),
            Value::Object(o) => o.borrow().state.as_ref().and_then(|s| s.get(key)),
            _ => None,
        }
    }

    /// The entries of a dict whose keys are strings, in order.
    pub fn str_entries(&self) -> Option<Vec<(String, Value)>> {
        match self {
            Value::Dict(d) => d.borrow().iter().map(|(k, v)| k.as_str().map(|k| (k.to_string(), v.clone()))).collect(),
            _ => None,
        }
    }

    /// The class of an object, if this is one.
    pub fn class(&self) -> Option<Rc<Global>> {
        match self {
            Value::Object(o) => Some(o.borrow().class.clone()),
            _ => None,
        }
    }

    /// A short name of the value's kind, for error messages.
    pub fn kind(&self) -> String {
        match self {
            Value::None => "None".into(),
            Value::Bool(_) => "a bool".into(),
            Value::Int(_) | Value::BigInt(_) => "an int".into(),
            Value::Float(_) => "a float".into(),
            Value::Str(_) => "a str".into(),
            Value::Bytes(_) => "bytes".into(),
            Value::Tuple(_) => "a tuple".into(),
            Value::List(_) => "a list".into(),
            Value::Dict(_) => "a dict".into(),
            Value::Set(_) => "a set".into(),
            Value::Global(g) => format!("the name {g}"),
            Value::Object(o) => format!("a {} object", o.borrow().class),
            Value::Host(_) => "a tensor or storage".into(),
        }
    }
}
