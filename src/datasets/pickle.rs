//! A subset of Python's pickle format (protocols 2 to 4, and 5 without out-of-band buffers):
//! enough to read the dicts of numpy arrays that `np.save`/`np.savez` write for object arrays.
//!
//! The pickle virtual machine runs without executing anything: a global (`numpy.dtype`,
//! `numpy.core.multiarray._reconstruct`, ...) stays a name, and a call (`REDUCE`, `NEWOBJ`)
//! stays a [`Value::Object`] holding the callable, its arguments and its `BUILD` state, for the
//! caller to interpret (see `npy::ndarray_from_pickle`). `serde-pickle` 1.2 was considered:
//! it can only replace unresolved globals by `None`, which loses the array data.
//!
//! # Example
//!
//! `pickle.dumps({'a': 1, 'b': [2.5, 'x'], 'c': numpy.dtype}, protocol=2)`, opcode by opcode:
//!
//! ```
//! use gcpose::datasets::pickle::{Value, loads};
//!
//! let mut p = b"\x80\x02}(".to_vec(); // PROTO 2, EMPTY_DICT, MARK
//! p.extend(b"X\x01\x00\x00\x00aK\x01"); // 'a', 1
//! p.extend(b"X\x01\x00\x00\x00b]G"); // 'b', EMPTY_LIST, BINFLOAT
//! p.extend(2.5f64.to_be_bytes());
//! p.extend(b"aX\x01\x00\x00\x00xa"); // APPEND, 'x', APPEND
//! p.extend(b"X\x01\x00\x00\x00ccnumpy\ndtype\n"); // 'c', GLOBAL
//! p.extend(b"u."); // SETITEMS, STOP
//! let v = loads(&p).expect("a valid stream");
//! assert_eq!((v.kind(), v.as_dict().map(<[_]>::len)), ("dict", Some(3)));
//! assert_eq!(v.get("a").expect("an entry").as_int(), Some(1));
//! let b = v.get("b").expect("an entry").as_seq().expect("a list");
//! assert_eq!((&b[0], b[1].as_str()), (&Value::Float(2.5), Some("x")));
//! assert!(v.get("c").expect("a global").is_global("numpy", "dtype"));
//! assert!(loads(&p[..p.len() - 1]).is_err()); // no STOP
//! ```

use std::rc::Rc;

/// A value of the pickle stream.
///
/// Example: [the module's](crate::datasets::pickle#example).
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// An integer that fits `i64`.
    Int(i64),
    /// A float.
    Float(f64),
    /// A text string.
    Str(String),
    /// A bytes object (also Python 2 `str` data, and `_codecs.encode(s, 'latin1')`).
    Bytes(Rc<[u8]>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A list.
    List(Vec<Value>),
    /// A dict, in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A set or frozenset.
    Set(Vec<Value>),
    /// A global name, `module.name`.
    Global {
        /// The module, such as `numpy`.
        module: String,
        /// The name, such as `dtype`.
        name: String,
    },
    /// The result of calling `callable(*args)` then `BUILD`ing it with `state`.
    Object {
        /// What was called (usually a [`Value::Global`]).
        callable: Box<Value>,
        /// The arguments (a tuple).
        args: Box<Value>,
        /// The state given to `BUILD`, if any.
        state: Option<Box<Value>>,
    },
}

impl Value {
    /// The text of a `Str` (or of UTF-8 `Bytes`, as Python 2 pickles store text).
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            Value::Bytes(b) => std::str::from_utf8(b).ok(),
            _ => None,
        }
    }

    /// The integer of an `Int` (or `Bool`).
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            _ => None,
        }
    }

    /// The items of a `Tuple` or `List`.
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn as_seq(&self) -> Option<&[Value]> {
        match self {
            Value::Tuple(v) | Value::List(v) => Some(v),
            _ => None,
        }
    }

    /// The entries of a `Dict`.
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn as_dict(&self) -> Option<&[(Value, Value)]> {
        match self {
            Value::Dict(d) => Some(d),
            _ => None,
        }
    }

    /// The value under a text key of a `Dict`.
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn get(&self, key: &str) -> Option<&Value> {
        self.as_dict()?
            .iter()
            .find(|(k, _)| k.as_str() == Some(key))
            .map(|(_, v)| v)
    }

    /// Whether this is the global `module.name`.
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn is_global(&self, module: &str, name: &str) -> bool {
        matches!(self, Value::Global { module: m, name: n } if m == module && n == name)
    }

    /// A short name of the variant, for error messages.
    ///
    /// Example: [the module's](crate::datasets::pickle#example).
    pub fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::Tuple(_) => "tuple",
            Value::List(_) => "list",
            Value::Dict(_) => "dict",
            Value::Set(_) => "set",
            Value::Global { .. } => "global",
            Value::Object { .. } => "object",
        }
    }
}

/// Objects live in an arena while the machine runs, because lists and dicts are filled after
/// they are memoized and every reference must see the filled object.
#[derive(Clone, Debug)]
enum Obj {
    Leaf(Value),
    Tuple(Vec<usize>),
    List(Vec<usize>),
    Dict(Vec<(usize, usize)>),
    Set(Vec<usize>),
    Object {
        callable: usize,
        args: usize,
        state: Option<usize>,
    },
}

/// Nesting deeper than this is refused (a recursive structure, or a hostile file).
const MAX_DEPTH: usize = 256;

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    arena: Vec<Obj>,
    stack: Vec<usize>,
    marks: Vec<usize>,
    memo: std::collections::HashMap<u64, usize>,
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| format!("pickle truncated at byte {} (wanted {n} more)", self.pos))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn uint(&mut self, n: usize) -> Result<u64, String> {
        let b = self.take(n)?;
        Ok(b.iter().rev().fold(0u64, |acc, &x| (acc << 8) | x as u64))
    }

    fn len(&mut self, n: usize) -> Result<usize, String> {
        let v = self.uint(n)?;
        usize::try_from(v).map_err(|_| format!("pickle length {v} too large"))
    }

    fn line(&mut self) -> Result<String, String> {
        let rest = &self.data[self.pos..];
        let end = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| format!("pickle: unterminated line at byte {}", self.pos))?;
        let s = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.pos += end + 1;
        Ok(s)
    }

    fn push(&mut self, o: Obj) {
        self.arena.push(o);
        self.stack.push(self.arena.len() - 1);
    }

    fn leaf(&mut self, v: Value) {
        self.push(Obj::Leaf(v));
    }

    fn pop(&mut self) -> Result<usize, String> {
        self.stack
            .pop()
            .ok_or_else(|| format!("pickle: stack underflow at byte {}", self.pos))
    }

    fn pop_mark(&mut self) -> Result<Vec<usize>, String> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| format!("pickle: no MARK at byte {}", self.pos))?;
        if m > self.stack.len() {
            return Err(format!("pickle: MARK above the stack at byte {}", self.pos));
        }
        Ok(self.stack.split_off(m))
    }

    fn top(&self) -> Result<usize, String> {
        self.stack
            .last()
            .copied()
            .ok_or_else(|| format!("pickle: empty stack at byte {}", self.pos))
    }

    fn text(&mut self, n: usize) -> Result<(), String> {
        let b = self.take(n)?;
        let s = std::str::from_utf8(b)
            .map_err(|_| format!("pickle: invalid UTF-8 before byte {}", self.pos))?;
        self.leaf(Value::Str(s.to_string()));
        Ok(())
    }

    fn bytes(&mut self, n: usize) -> Result<(), String> {
        let b = self.take(n)?;
        self.leaf(Value::Bytes(Rc::from(b)));
        Ok(())
    }

    fn add_items(&mut self, target: usize, items: Vec<usize>, op: &str) -> Result<(), String> {
        match &mut self.arena[target] {
            Obj::List(v) | Obj::Set(v) => v.extend(items),
            Obj::Dict(d) => {
                if items.len() % 2 != 0 {
                    return Err(format!("pickle: {op} with an odd number of items"));
                }
                d.extend(items.chunks(2).map(|c| (c[0], c[1])));
            }
            _ => return Err(format!("pickle: {op} on a value that is not a container")),
        }
        Ok(())
    }

    fn run(&mut self) -> Result<usize, String> {
        loop {
            let at = self.pos;
            let op = self.take(1)?[0];
            match op {
                0x80 => {
                    let proto = self.take(1)?[0];
                    if proto > 5 {
                        return Err(format!("pickle protocol {proto} is not supported"));
                    }
                }
                0x95 => {
                    self.take(8)?; // FRAME: a size hint
                }
                b'.' => return self.pop(),
                b'(' => self.marks.push(self.stack.len()),
                b')' => self.push(Obj::Tuple(Vec::new())),
                b']' => self.push(Obj::List(Vec::new())),
                b'}' => self.push(Obj::Dict(Vec::new())),
                0x8f => self.push(Obj::Set(Vec::new())),
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items));
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    if self.stack.len() < n {
                        return Err(format!("pickle: TUPLE{n} on a short stack at byte {at}"));
                    }
                    let items = self.stack.split_off(self.stack.len() - n);
                    self.push(Obj::Tuple(items));
                }
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::List(items));
                }
                b'd' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Dict(Vec::new()));
                    let t = self.top()?;
                    self.add_items(t, items, "DICT")?;
                }
                0x91 => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Set(items));
                }
                b'a' => {
                    let v = self.pop()?;
                    let t = self.top()?;
                    self.add_items(t, vec![v], "APPEND")?;
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let t = self.top()?;
                    self.add_items(t, vec![k, v], "SETITEM")?;
                }
                b'e' | b'u' | 0x90 => {
                    let items = self.pop_mark()?;
                    let t = self.top()?;
                    self.add_items(t, items, "APPENDS/SETITEMS/ADDITEMS")?;
                }
                b'N' => self.leaf(Value::None),
                0x88 => self.leaf(Value::Bool(true)),
                0x89 => self.leaf(Value::Bool(false)),
                b'J' => {
                    let v = self.uint(4)? as u32 as i32;
                    self.leaf(Value::Int(v as i64));
                }
                b'K' => {
                    let v = self.uint(1)?;
                    self.leaf(Value::Int(v as i64));
                }
                b'M' => {
                    let v = self.uint(2)?;
                    self.leaf(Value::Int(v as i64));
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a {
                        self.len(1)?
                    } else {
                        self.len(4)?
                    };
                    let b = self.take(n)?;
                    if n > 8 {
                        return Err(format!("pickle: integer of {n} bytes at byte {at}"));
                    }
                    let mut v: i64 = 0;
                    for (i, &x) in b.iter().enumerate() {
                        v |= (x as i64) << (8 * i);
                    }
                    if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                        v -= 1i64 << (8 * n);
                    }
                    self.leaf(Value::Int(v));
                }
                b'G' => {
                    let b: [u8; 8] = self.take(8)?.try_into().map_err(|_| "pickle: float")?;
                    self.leaf(Value::Float(f64::from_be_bytes(b)));
                }
                b'X' => {
                    let n = self.len(4)?;
                    self.text(n)?;
                }
                0x8c => {
                    let n = self.len(1)?;
                    self.text(n)?;
                }
                0x8d => {
                    let n = self.len(8)?;
                    self.text(n)?;
                }
                b'B' | b'T' => {
                    let n = self.len(4)?;
                    self.bytes(n)?;
                }
                b'C' | b'U' => {
                    let n = self.len(1)?;
                    self.bytes(n)?;
                }
                0x8e => {
                    let n = self.len(8)?;
                    self.bytes(n)?;
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    self.leaf(Value::Global { module, name });
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let text = |m: &Self, i: usize| match &m.arena[i] {
                        Obj::Leaf(Value::Str(s)) => Ok(s.clone()),
                        _ => Err(format!("pickle: STACK_GLOBAL of a non-string at byte {at}")),
                    };
                    let (module, name) = (text(self, module)?, text(self, name)?);
                    self.leaf(Value::Global { module, name });
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    self.push(Obj::Object {
                        callable,
                        args,
                        state: None,
                    });
                }
                0x92 => {
                    let _kwargs = self.pop()?;
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    self.push(Obj::Object {
                        callable,
                        args,
                        state: None,
                    });
                }
                b'b' => {
                    let s = self.pop()?;
                    let t = self.top()?;
                    match &mut self.arena[t] {
                        Obj::Object { state, .. } => *state = Some(s),
                        _ => return Err(format!("pickle: BUILD on a non-object at byte {at}")),
                    }
                }
                b'q' | b'r' => {
                    let i = if op == b'q' {
                        self.uint(1)?
                    } else {
                        self.uint(4)?
                    };
                    let t = self.top()?;
                    self.memo.insert(i, t);
                }
                0x94 => {
                    let t = self.top()?;
                    let i = self.memo.len() as u64;
                    self.memo.insert(i, t);
                }
                b'h' | b'j' => {
                    let i = if op == b'h' {
                        self.uint(1)?
                    } else {
                        self.uint(4)?
                    };
                    let v = *self
                        .memo
                        .get(&i)
                        .ok_or_else(|| format!("pickle: memo {i} unset at byte {at}"))?;
                    self.stack.push(v);
                }
                b'0' => {
                    self.pop()?;
                }
                b'2' => {
                    let t = self.top()?;
                    self.stack.push(t);
                }
                b'1' => {
                    self.pop_mark()?;
                }
                other => {
                    return Err(format!(
                        "pickle opcode 0x{other:02x} at byte {at} is not supported"
                    ));
                }
            }
        }
    }

    fn value(&self, i: usize, depth: usize) -> Result<Value, String> {
        if depth > MAX_DEPTH {
            return Err("pickle: structure nested too deeply or recursive".into());
        }
        let all = |v: &[usize]| -> Result<Vec<Value>, String> {
            v.iter().map(|&j| self.value(j, depth + 1)).collect()
        };
        Ok(match &self.arena[i] {
            Obj::Leaf(v) => v.clone(),
            Obj::Tuple(v) => Value::Tuple(all(v)?),
            Obj::List(v) => Value::List(all(v)?),
            Obj::Set(v) => Value::Set(all(v)?),
            Obj::Dict(d) => Value::Dict(
                d.iter()
                    .map(|&(k, v)| Ok((self.value(k, depth + 1)?, self.value(v, depth + 1)?)))
                    .collect::<Result<_, String>>()?,
            ),
            Obj::Object {
                callable,
                args,
                state,
            } => {
                let callable = self.value(*callable, depth + 1)?;
                let args = self.value(*args, depth + 1)?;
                // Protocol 2 writes bytes as `_codecs.encode(text, 'latin1')`.
                if callable.is_global("_codecs", "encode") {
                    if let Some([Value::Str(s), enc]) = args.as_seq() {
                        if enc
                            .as_str()
                            .is_some_and(|e| e.eq_ignore_ascii_case("latin1"))
                        {
                            let b: Option<Vec<u8>> =
                                s.chars().map(|c| u8::try_from(c as u32).ok()).collect();
                            if let Some(b) = b {
                                return Ok(Value::Bytes(Rc::from(b)));
                            }
                        }
                    }
                }
                Value::Object {
                    callable: Box::new(callable),
                    args: Box::new(args),
                    state: match state {
                        Some(s) => Some(Box::new(self.value(*s, depth + 1)?)),
                        None => None,
                    },
                }
            }
        })
    }
}

/// Runs a pickle stream to its `STOP` and returns the value it built. Errors say which opcode
/// at which byte is unsupported or malformed.
///
/// Example: [the module's](crate::datasets::pickle#example).
pub fn loads(data: &[u8]) -> Result<Value, String> {
    let mut m = Machine {
        data,
        pos: 0,
        arena: Vec::new(),
        stack: Vec::new(),
        marks: Vec::new(),
        memo: Default::default(),
    };
    let root = m.run()?;
    m.value(root, 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_protocol_4_dict_with_memo_references() {
        // pickle.dumps({'a': [1, -2, 3.5], 'b': ('x', b'yz', None, True), 'c': 70000}, 4),
        // then a second reference to the list via the memo, written out by hand.
        let data: &[u8] = b"\x80\x04\x95\x00\x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x01a\x94]\x94(K\x01J\xfe\xff\xff\xffG@\x0c\x00\x00\x00\x00\x00\x00e\x8c\x01b\x94(\x8c\x01x\x94C\x02yz\x94N\x88t\x94\x8c\x01c\x94J\x70\x11\x01\x00\x8c\x01d\x94h\x02u.";
        let v = loads(data).unwrap();
        assert_eq!(
            v.get("a"),
            Some(&Value::List(vec![
                Value::Int(1),
                Value::Int(-2),
                Value::Float(3.5)
            ]))
        );
        let b = v.get("b").unwrap().as_seq().unwrap();
        assert_eq!(b[0].as_str(), Some("x"));
        assert_eq!(b[1], Value::Bytes(Rc::from(&b"yz"[..])));
        assert_eq!((&b[2], &b[3]), (&Value::None, &Value::Bool(true)));
        assert_eq!(v.get("c"), Some(&Value::Int(70000)));
        // `d` is the memoized list, filled after it was memoized.
        assert_eq!(v.get("d"), v.get("a"));
    }

    #[test]
    fn reduce_and_build_keep_the_call_and_the_state() {
        // GLOBAL numpy dtype, ('f4', False, True), REDUCE, state (3, '<'), BUILD.
        let data: &[u8] = b"\x80\x03cnumpy\ndtype\nq\x00X\x02\x00\x00\x00f4q\x01\x89\x88\x87q\x02Rq\x03K\x03X\x01\x00\x00\x00<q\x04\x86q\x05b.";
        let v = loads(data).unwrap();
        let Value::Object {
            callable,
            args,
            state,
        } = v
        else {
            panic!("not an object");
        };
        assert!(callable.is_global("numpy", "dtype"));
        assert_eq!(args.as_seq().unwrap()[0].as_str(), Some("f4"));
        assert_eq!(state.unwrap().as_seq().unwrap()[1].as_str(), Some("<"));
    }

    #[test]
    fn malformed_streams_are_errors_naming_the_byte() {
        assert!(loads(b"\x80\x04K").unwrap_err().contains("truncated"));
        assert!(
            loads(b"\x80\x04\xff")
                .unwrap_err()
                .contains("0xff at byte 2")
        );
        assert!(loads(b"\x80\x04h\x05.").unwrap_err().contains("memo 5"));
        assert!(loads(b"\x80\x04.").unwrap_err().contains("underflow"));
        // LONG1 of -1 and of 255.
        assert_eq!(loads(b"\x8a\x01\xff.").unwrap(), Value::Int(-1));
        assert_eq!(loads(b"\x8a\x02\xff\x00.").unwrap(), Value::Int(255));
    }
}
