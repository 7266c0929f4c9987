//! The stack machine: each opcode's effect on the stack, the memo and the marks.

use std::cell::RefCell;
use std::rc::Rc;

use super::builtins::builtin;
use super::value::{Global, Object, Value};
use super::Host;
use crate::checkpoint::torch::TorchError;

/// Run the pickle program `bytes` to its `STOP` and return the value it leaves.
pub fn load(bytes: &[u8], host: &mut dyn Host) -> Result<Value, TorchError> {
    Machine { bytes, pos: 0, stack: Vec::new(), marks: Vec::new(), memo: Vec::new(), host }.run()
}

struct Machine<'a> {
    bytes: &'a [u8],
    pos: usize,
    stack: Vec<Value>,
    /// Stack depths at each `MARK`.
    marks: Vec<usize>,
    memo: Vec<Option<Value>>,
    host: &'a mut dyn Host,
}

/// The largest memo index accepted (a `LONG_BINPUT` with a huge index would otherwise allocate it).
const MAX_MEMO: usize = 1 << 24;

impl Machine<'_> {
    fn run(mut self) -> Result<Value, TorchError> {
        loop {
            let at = self.pos;
            let op = self.take(1, at)?[0];
            if op == b'.' {
                return self.pop(at);
            }
            self.step(op, at)?;
        }
    }

    fn bad(&self, offset: usize, reason: impl Into<String>) -> TorchError {
        TorchError::Pickle { offset, reason: reason.into() }
    }

    fn take(&mut self, n: usize, at: usize) -> Result<&[u8], TorchError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else { return Err(self.bad(at, "the program ends before its STOP")) };
        let out = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn uint(&mut self, n: usize, at: usize) -> Result<u64, TorchError> {
        let b = self.take(n, at)?;
        Ok(b.iter().rev().fold(0u64, |acc, &x| (acc << 8) | x as u64))
    }

    fn len(&mut self, n: usize, at: usize) -> Result<usize, TorchError> {
        let len = self.uint(n, at)?;
        usize::try_from(len).ok().filter(|&l| l <= self.bytes.len()).ok_or_else(|| self.bad(at, format!("a length of {len} bytes runs past the program")))
    }

    fn line(&mut self, at: usize) -> Result<String, TorchError> {
        let rest = &self.bytes[self.pos..];
        let Some(end) = rest.iter().position(|&b| b == b'\n') else { return Err(self.bad(at, "a text argument has no end of line")) };
        let text = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.pos += end + 1;
        Ok(text)
    }

    fn utf8(&mut self, n: usize, at: usize) -> Result<Value, TorchError> {
        let b = self.take(n, at)?;
        match std::str::from_utf8(b) {
            Ok(s) => Ok(Value::Str(s.into())),
            Err(_) => Err(self.bad(at, "a string is not valid UTF-8")),
        }
    }

    fn pop(&mut self, at: usize) -> Result<Value, TorchError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.bad(at, "an opcode pops from an empty stack"));
        }
        Ok(self.stack.pop().expect("stack checked non-empty"))
    }

    fn top(&mut self, at: usize) -> Result<&mut Value, TorchError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.bad(at, "an opcode reads an empty stack"));
        }
        Ok(self.stack.last_mut().expect("stack checked non-empty"))
    }

    /// The values above the last `MARK`, which is removed.
    fn pop_mark(&mut self, at: usize) -> Result<Vec<Value>, TorchError> {
        let Some(depth) = self.marks.pop() else { return Err(self.bad(at, "an opcode needs a MARK and there is none")) };
        Ok(self.stack.split_off(depth))
    }

    fn push(&mut self, v: Value) {
        self.stack.push(v);
    }

    fn memo_put(&mut self, index: usize, at: usize) -> Result<(), TorchError> {
        if index >= MAX_MEMO {
            return Err(self.bad(at, format!("memo index {index} is out of range")));
        }
        let v = self.top(at)?.clone();
        if self.memo.len() <= index {
            self.memo.resize(index + 1, None);
        }
        self.memo[index] = Some(v);
        Ok(())
    }

    fn memo_get(&mut self, index: usize, at: usize) -> Result<(), TorchError> {
        match self.memo.get(index).cloned().flatten() {
            Some(v) => {
                self.push(v);
                Ok(())
            }
            None => Err(self.bad(at, format!("memo index {index} was never stored"))),
        }
    }

    fn step(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        match op {
            0x80 => {
                let proto = self.take(1, at)?[0];
                if proto > 5 {
                    return Err(self.bad(at, format!("pickle protocol {proto} is newer than 5")));
                }
            }
            0x95 => {
                self.take(8, at)?; // FRAME: a length hint only
            }
            b'(' => self.marks.push(self.stack.len()),
            b'0' => {
                self.pop(at)?;
            }
            b'1' => {
                self.pop_mark(at)?;
            }
            b'2' => {
                let v = self.top(at)?.clone();
                self.push(v);
            }
            _ => return self.step_value(op, at),
        }
        Ok(())
    }

    fn step_value(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        let v = match op {
            b'N' => Value::None,
            0x88 => Value::Bool(true),
            0x89 => Value::Bool(false),
            b'J' => Value::Int(self.uint(4, at)? as u32 as i32 as i64),
            b'K' => Value::Int(self.uint(1, at)? as i64),
            b'M' => Value::Int(self.uint(2, at)? as i64),
            0x8a => {
                let n = self.len(1, at)?;
                long(self.take(n, at)?)
            }
            0x8b => {
                let n = self.len(4, at)?;
                long(self.take(n, at)?)
            }
            b'I' => int_line(&self.line(at)?).ok_or_else(|| self.bad(at, "INT has no integer"))?,
            b'L' => {
                let text = self.line(at)?;
                int_line(text.trim_end_matches('L')).ok_or_else(|| self.bad(at, "LONG has no integer"))?
            }
            b'G' => Value::Float(f64::from_be_bytes(self.take(8, at)?.try_into().expect("8 bytes"))),
            b'F' => Value::Float(self.line(at)?.trim().parse().map_err(|_| self.bad(at, "FLOAT has no number"))?),
            _ => return self.step_text(op, at),
        };
        self.push(v);
        Ok(())
    }

    fn step_text(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        let v = match op {
            b'X' => {
                let n = self.len(4, at)?;
                self.utf8(n, at)?
            }
            0x8c => {
                let n = self.len(1, at)?;
                self.utf8(n, at)?
            }
            0x8d => {
                let n = self.len(8, at)?;
                self.utf8(n, at)?
            }
            // Python 2 byte strings, read as text (torch's names are ASCII).
            b'T' => {
                let n = self.len(4, at)?;
                Value::Str(String::from_utf8_lossy(self.take(n, at)?).into())
            }
            b'U' => {
                let n = self.len(1, at)?;
                Value::Str(String::from_utf8_lossy(self.take(n, at)?).into())
            }
            b'B' | b'C' | 0x8e | 0x96 => {
                let width = match op {
                    b'B' => 4,
                    b'C' => 1,
                    _ => 8,
                };
                let n = self.len(width, at)?;
                Value::Bytes(self.take(n, at)?.into())
            }
            _ => return self.step_container(op, at),
        };
        self.push(v);
        Ok(())
    }

    fn step_container(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        match op {
            b')' => self.push(Value::Tuple(Rc::from(Vec::new()))),
            b't' => {
                let items = self.pop_mark(at)?;
                self.push(Value::Tuple(items.into()));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                let mut items = Vec::with_capacity(n);
                for _ in 0..n {
                    items.push(self.pop(at)?);
                }
                items.reverse();
                self.push(Value::Tuple(items.into()));
            }
            b']' => self.push(Value::List(Rc::new(RefCell::new(Vec::new())))),
            b'l' => {
                let items = self.pop_mark(at)?;
                self.push(Value::List(Rc::new(RefCell::new(items))));
            }
            b'}' => self.push(Value::Dict(Rc::new(RefCell::new(Vec::new())))),
            b'd' => {
                let items = self.pop_mark(at)?;
                let pairs = pairs(items).ok_or_else(|| self.bad(at, "DICT has an odd number of items"))?;
                self.push(Value::Dict(Rc::new(RefCell::new(pairs))));
            }
            0x8f => self.push(Value::Set(Rc::new(RefCell::new(Vec::new())))),
            0x91 => {
                let items = self.pop_mark(at)?;
                self.push(Value::Set(Rc::new(RefCell::new(items))));
            }
            b'a' => {
                let v = self.pop(at)?;
                self.extend(vec![v], at)?;
            }
            b'e' | 0x90 => {
                let items = self.pop_mark(at)?;
                self.extend(items, at)?;
            }
            b's' => {
                let v = self.pop(at)?;
                let k = self.pop(at)?;
                self.set_items(vec![(k, v)], at)?;
            }
            b'u' => {
                let items = self.pop_mark(at)?;
                let pairs = pairs(items).ok_or_else(|| self.bad(at, "SETITEMS has an odd number of items"))?;
                self.set_items(pairs, at)?;
            }
            _ => return self.step_memo(op, at),
        }
        Ok(())
    }

    fn extend(&mut self, items: Vec<Value>, at: usize) -> Result<(), TorchError> {
        match self.top(at)? {
            Value::List(l) | Value::Set(l) => {
                l.borrow_mut().extend(items);
                Ok(())
            }
            other => {
                let kind = other.kind();
                Err(self.bad(at, format!("APPEND(S)/ADDITEMS onto {kind}")))
            }
        }
    }

    fn set_items(&mut self, pairs: Vec<(Value, Value)>, at: usize) -> Result<(), TorchError> {
        match self.top(at)? {
            Value::Dict(d) => {
                let mut d = d.borrow_mut();
                for (k, v) in pairs {
                    // A repeated key replaces its value in place, as a dict does.
                    match d.iter_mut().find(|(old, _)| same_key(old, &k)) {
                        Some(slot) => slot.1 = v,
                        None => d.push((k, v)),
                    }
                }
                Ok(())
            }
            other => {
                let kind = other.kind();
                Err(self.bad(at, format!("SETITEM(S) onto {kind}")))
            }
        }
    }

    fn step_memo(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        match op {
            b'q' => {
                let i = self.uint(1, at)? as usize;
                self.memo_put(i, at)
            }
            b'r' => {
                let i = self.uint(4, at)? as usize;
                self.memo_put(i, at)
            }
            b'p' => {
                let i = self.line(at)?.trim().parse().map_err(|_| self.bad(at, "PUT has no index"))?;
                self.memo_put(i, at)
            }
            0x94 => {
                let i = self.memo.len();
                self.memo_put(i, at)
            }
            b'h' => {
                let i = self.uint(1, at)? as usize;
                self.memo_get(i, at)
            }
            b'j' => {
                let i = self.uint(4, at)? as usize;
                self.memo_get(i, at)
            }
            b'g' => {
                let i = self.line(at)?.trim().parse().map_err(|_| self.bad(at, "GET has no index"))?;
                self.memo_get(i, at)
            }
            _ => self.step_object(op, at),
        }
    }

    fn step_object(&mut self, op: u8, at: usize) -> Result<(), TorchError> {
        match op {
            b'c' => {
                let module = self.line(at)?;
                let name = self.line(at)?;
                self.push(Value::Global(Rc::new(Global { module, name })));
            }
            0x93 => {
                let name = self.pop(at)?;
                let module = self.pop(at)?;
                let (Some(module), Some(name)) = (module.as_str(), name.as_str()) else {
                    return Err(self.bad(at, "STACK_GLOBAL needs two strings"));
                };
                self.push(Value::Global(Rc::new(Global { module: module.to_string(), name: name.to_string() })));
            }
            b'R' => {
                let args = self.pop(at)?;
                let callable = self.pop(at)?;
                let v = self.reduce(callable, args, at)?;
                self.push(v);
            }
            0x81 => {
                let args = self.pop(at)?;
                let class = self.pop(at)?;
                let v = self.new_object(class, args, at)?;
                self.push(v);
            }
            0x92 => {
                self.pop(at)?; // NEWOBJ_EX's keyword arguments: kept out of the data
                let args = self.pop(at)?;
                let class = self.pop(at)?;
                let v = self.new_object(class, args, at)?;
                self.push(v);
            }
            b'b' => {
                let state = self.pop(at)?;
                self.build(state, at)?;
            }
            b'Q' => {
                let pid = self.pop(at)?;
                let v = self.host.persistent_load(pid).map_err(|r| self.bad(at, r))?;
                self.push(v);
            }
            b'P' => {
                let pid = Value::Str(self.line(at)?.into());
                let v = self.host.persistent_load(pid).map_err(|r| self.bad(at, r))?;
                self.push(v);
            }
            _ => return Err(TorchError::UnknownOpcode { opcode: op, offset: at }),
        }
        Ok(())
    }

    fn new_object(&mut self, class: Value, args: Value, at: usize) -> Result<Value, TorchError> {
        let Value::Global(class) = class else { return Err(self.bad(at, format!("NEWOBJ of {}, not a class", class.kind()))) };
        let args = args.items().ok_or_else(|| self.bad(at, "NEWOBJ arguments are not a tuple"))?;
        Ok(Value::Object(Rc::new(RefCell::new(Object { class, args, state: None }))))
    }

    fn build(&mut self, state: Value, at: usize) -> Result<(), TorchError> {
        match self.top(at)? {
            Value::Object(o) => {
                o.borrow_mut().state = Some(state);
                Ok(())
            }
            // torch tensors pickled with extra Python attributes: the attributes are not weights.
            Value::Host(_) => Ok(()),
            other => {
                let kind = other.kind();
                Err(self.bad(at, format!("BUILD on {kind}")))
            }
        }
    }

    fn reduce(&mut self, callable: Value, args: Value, at: usize) -> Result<Value, TorchError> {
        let Value::Global(g) = callable else { return Err(self.bad(at, format!("REDUCE calls {}, not a function", callable.kind()))) };
        let args = args.items().ok_or_else(|| self.bad(at, format!("REDUCE of {g} with arguments that are not a tuple")))?;
        if let Some(v) = builtin(&g, &args) {
            return v.map_err(|r| self.bad(at, format!("{g}: {r}")));
        }
        match self.host.call(&g, &args) {
            Some(v) => v.map_err(|r| self.bad(at, format!("{g}: {r}"))),
            None => Err(TorchError::UnknownGlobal { name: g.to_string(), offset: at }),
        }
    }
}

fn pairs(items: Vec<Value>) -> Option<Vec<(Value, Value)>> {
    if !items.len().is_multiple_of(2) {
        return None;
    }
    let mut out = Vec::with_capacity(items.len() / 2);
    let mut it = items.into_iter();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Some(out)
}

fn same_key(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Str(x), Value::Str(y)) => x == y,
        (Value::Int(x), Value::Int(y)) => x == y,
        _ => false,
    }
}

/// A little-endian two's complement integer of any width.
fn long(bytes: &[u8]) -> Value {
    if bytes.len() > 8 {
        return Value::BigInt(bytes.into());
    }
    if bytes.is_empty() {
        return Value::Int(0);
    }
    let mut buf = [if bytes[bytes.len() - 1] & 0x80 != 0 { 0xff } else { 0 }; 8];
    buf[..bytes.len()].copy_from_slice(bytes);
    Value::Int(i64::from_le_bytes(buf))
}

fn int_line(text: &str) -> Option<Value> {
    match text.trim() {
        "00" => Some(Value::Bool(false)),
        "01" => Some(Value::Bool(true)),
        t => t.parse().ok().map(Value::Int),
    }
}
