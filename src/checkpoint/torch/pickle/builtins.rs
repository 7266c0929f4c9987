//! The few Python functions a pickle may call whose results are plain data: containers, objects
//! rebuilt by `copyreg`, and the bytes protocol 2 writes through `_codecs.encode`.

use std::cell::RefCell;
use std::rc::Rc;

use super::value::{Global, Object, Shared, Value};

/// The Python functions whose results are plain data: containers, and objects rebuilt by copyreg.
pub(super) fn builtin(g: &Global, args: &[Value]) -> Option<Result<Value, String>> {
    let items = |args: &[Value]| match args {
        [] => Ok(Vec::new()),
        [v] => v.items().ok_or_else(|| format!("needs a list, got {}", v.kind())),
        _ => Err("takes at most one argument".to_string()),
    };
    let v = if g.is("collections", "OrderedDict") || g.is("builtins", "dict") {
        items(args).and_then(|i| {
            let pairs: Option<Vec<_>> = i.into_iter().map(|p| p.items().filter(|p| p.len() == 2).map(|p| (p[0].clone(), p[1].clone()))).collect();
            pairs.map(|p| Value::Dict(shared(p))).ok_or_else(|| "items are not pairs".to_string())
        })
    } else if g.is("builtins", "set") || g.is("builtins", "frozenset") {
        items(args).map(|i| Value::Set(shared(i)))
    } else if g.is("builtins", "list") {
        items(args).map(|i| Value::List(shared(i)))
    } else if g.is("builtins", "tuple") {
        items(args).map(|i| Value::Tuple(i.into()))
    } else if g.is("copyreg", "_reconstructor") {
        // copyreg._reconstructor(cls, base, state): an instance of cls, its state set by BUILD.
        match args.first() {
            Some(Value::Global(class)) => Ok(Value::Object(shared(Object { class: class.clone(), args: Vec::new(), state: None }))),
            _ => Err("needs a class".to_string()),
        }
    } else if g.is("_codecs", "encode") {
        // How protocol 2 writes Python 3 bytes: encode(text, 'latin1').
        match args {
            [Value::Str(s), ..] => Ok(Value::Bytes(s.chars().map(|c| c as u32 as u8).collect::<Vec<u8>>().into())),
            _ => Err("needs a string".to_string()),
        }
    } else {
        return None;
    };
    Some(v)
}

fn shared<T>(v: T) -> Shared<T> {
    Rc::new(RefCell::new(v))
}
