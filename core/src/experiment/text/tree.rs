//! The one typed reader of the experiment schema.
//!
//! Either format is first read into an untyped [`Node`] tree (TOML by the
//! toml crate, JSON by serde_json: syntax errors are theirs, with their
//! line), then the schema's `Deserialize` runs once over the tree through
//! [`NodeDe`], which knows where it is and puts the key path on the first
//! error raised below it (as serde_path_to_error does over a format's own
//! deserializer). One instance of the schema's deserialising code for both
//! formats instead of one a format, each wrapped in path tracking: the lab's
//! wasm carries it once.
//!
//! The tree keeps what each format's deserializer handed out: keys in
//! document order (duplicates too, so serde's "duplicate field" still
//! fires), integers as signed or unsigned as they were visited, JSON's
//! null. So a visitor sees the same calls it would see from the format.

use alloc::borrow::ToOwned;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

use serde::de::{self, DeserializeSeed, Deserializer, IntoDeserializer, Visitor};
use serde::forward_to_deserialize_any;
use serde::ser;

/// A value as a format's deserializer visited it.
#[derive(Debug)]
pub(super) enum Node {
    /// JSON's null.
    Null,
    Bool(bool),
    I64(i64),
    U64(u64),
    F64(f64),
    Str(String),
    Seq(Vec<Node>),
    /// A table, in document order.
    Map(Vec<(String, Node)>),
}

impl<'de> de::Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Node;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a value")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
                Ok(Node::Bool(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
                Ok(Node::I64(v))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
                Ok(Node::U64(v))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
                Ok(Node::F64(v))
            }
            fn visit_str<E>(self, v: &str) -> Result<Node, E> {
                Ok(Node::Str(v.to_owned()))
            }
            fn visit_string<E>(self, v: String) -> Result<Node, E> {
                Ok(Node::Str(v))
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_none<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Node, D::Error> {
                de::Deserialize::deserialize(d)
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut out = Vec::new();
                while let Some(v) = seq.next_element()? {
                    out.push(v);
                }
                Ok(Node::Seq(out))
            }
            fn visit_map<A: de::MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut out = Vec::new();
                while let Some(kv) = map.next_entry::<String, Node>()? {
                    out.push(kv);
                }
                Ok(Node::Map(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// One step of a key path.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Seg {
    Key(String),
    Index(usize),
}

/// The key path as the error messages spell it: `reference.component[0].x`,
/// "" for the whole file.
pub(super) fn path_string(segs: &[Seg]) -> String {
    let mut s = String::new();
    for seg in segs {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => {
                s.push('[');
                s.push_str(&i.to_string());
                s.push(']');
            }
        }
    }
    s
}

/// Where [`NodeDe`] stands: a chain of keys and indices up to the root.
#[derive(Clone, Copy)]
enum Chain<'a> {
    Root,
    Key(&'a Chain<'a>, &'a str),
    Index(&'a Chain<'a>, usize),
}

impl Chain<'_> {
    fn segs(&self) -> Vec<Seg> {
        let mut out = Vec::new();
        let mut c = self;
        loop {
            match c {
                Chain::Root => break,
                Chain::Key(p, k) => {
                    out.push(Seg::Key((*k).to_owned()));
                    c = p;
                }
                Chain::Index(p, i) => {
                    out.push(Seg::Index(*i));
                    c = p;
                }
            }
        }
        out.reverse();
        out
    }
}

/// A refusal of the typed read: serde's message and where it arose.
#[derive(Debug)]
pub(super) struct Error {
    pub msg: String,
    /// The innermost place the error passed through (set once).
    pub path: Option<Vec<Seg>>,
}

impl Error {
    fn at(mut self, chain: &Chain<'_>) -> Self {
        if self.path.is_none() {
            self.path = Some(chain.segs());
        }
        self
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.msg)
    }
}

impl core::error::Error for Error {}

/// JSON's null is the only unit a tree holds: named as serde_json names it.
struct Shown<'a>(de::Unexpected<'a>);

impl fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            de::Unexpected::Unit => f.write_str("null"),
            u => fmt::Display::fmt(&u, f),
        }
    }
}

impl de::Error for Error {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Self {
            msg: msg.to_string(),
            path: None,
        }
    }

    fn invalid_type(unexp: de::Unexpected<'_>, exp: &dyn de::Expected) -> Self {
        Self::custom(format_args!(
            "invalid type: {}, expected {}",
            Shown(unexp),
            exp
        ))
    }

    fn invalid_value(unexp: de::Unexpected<'_>, exp: &dyn de::Expected) -> Self {
        Self::custom(format_args!(
            "invalid value: {}, expected {}",
            Shown(unexp),
            exp
        ))
    }
}

/// Reads `T` from `node`; an error carries its key path.
pub(super) fn read<'de, T: de::Deserialize<'de>>(node: &'de Node) -> Result<T, Error> {
    let root = Chain::Root;
    T::deserialize(NodeDe { node, chain: &root }).map_err(|e| e.at(&root))
}

/// The deserializer over one node of the tree, at its place in the file.
struct NodeDe<'de, 'c> {
    node: &'de Node,
    chain: &'c Chain<'c>,
}

impl<'de> Deserializer<'de> for NodeDe<'de, '_> {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let chain = self.chain;
        match self.node {
            Node::Null => v.visit_unit(),
            Node::Bool(b) => v.visit_bool(*b),
            Node::I64(i) => v.visit_i64(*i),
            Node::U64(u) => v.visit_u64(*u),
            Node::F64(x) => v.visit_f64(*x),
            Node::Str(s) => v.visit_borrowed_str(s),
            Node::Seq(items) => v.visit_seq(SeqDe {
                items: items.iter(),
                index: 0,
                chain,
            }),
            Node::Map(entries) => v.visit_map(MapDe {
                entries: entries.iter(),
                value: None,
                chain,
            }),
        }
        .map_err(|e| e.at(chain))
    }

    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let chain = self.chain;
        match self.node {
            Node::Null => v.visit_none(),
            _ => v.visit_some(self),
        }
        .map_err(|e| e.at(chain))
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        v: V,
    ) -> Result<V::Value, Error> {
        let chain = self.chain;
        v.visit_newtype_struct(self).map_err(|e| e.at(chain))
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        let chain = self.chain;
        match self.node {
            Node::Str(s) => v.visit_enum(s.as_str().into_deserializer()),
            Node::Map(entries) if entries.len() == 1 => v.visit_enum(EnumDe {
                key: &entries[0].0,
                value: &entries[0].1,
                chain,
            }),
            _ => return self.deserialize_any(v),
        }
        .map_err(|e| e.at(chain))
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        v.visit_unit()
    }

    // The typed requests visit only the kinds their visitors take and
    // refuse the others as those visitors' defaults would (the same
    // words): each of the schema's many fields then instantiates one
    // visitor call, not eight.
    fn deserialize_bool<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self.node {
            Node::Bool(b) => v.visit_bool(*b),
            n => Err(refused(n, &v)),
        }
        .map_err(|e| e.at(self.chain))
    }

    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self.node {
            Node::F64(x) => v.visit_f64(*x),
            Node::I64(i) => v.visit_i64(*i),
            Node::U64(u) => v.visit_u64(*u),
            n => Err(refused(n, &v)),
        }
        .map_err(|e| e.at(self.chain))
    }

    fn deserialize_u64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        self.deserialize_f64(v)
    }

    fn deserialize_str<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        match self.node {
            Node::Str(s) => v.visit_borrowed_str(s),
            n => Err(refused(n, &v)),
        }
        .map_err(|e| e.at(self.chain))
    }

    fn deserialize_string<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        self.deserialize_str(v)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let chain = self.chain;
        match self.node {
            Node::Seq(items) => v.visit_seq(SeqDe {
                items: items.iter(),
                index: 0,
                chain,
            }),
            n => Err(refused(n, &v)),
        }
        .map_err(|e| e.at(chain))
    }

    fn deserialize_map<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let chain = self.chain;
        match self.node {
            Node::Map(entries) => v.visit_map(MapDe {
                entries: entries.iter(),
                value: None,
                chain,
            }),
            n => Err(refused(n, &v)),
        }
        .map_err(|e| e.at(chain))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        match self.node {
            // serde's structs also read from a sequence of their fields.
            Node::Seq(_) => self.deserialize_seq(v),
            _ => self.deserialize_map(v),
        }
    }

    forward_to_deserialize_any! {
        i8 i16 i32 i64 i128 u8 u16 u32 u128 f32 char
        bytes byte_buf unit unit_struct tuple tuple_struct identifier
    }
}

/// The refusal a visitor's default gives a node it does not take.
#[cold]
fn refused(node: &Node, exp: &dyn de::Expected) -> Error {
    use de::Unexpected as U;
    let u = match node {
        Node::Null => U::Unit,
        Node::Bool(b) => U::Bool(*b),
        Node::I64(i) => U::Signed(*i),
        Node::U64(u) => U::Unsigned(*u),
        Node::F64(x) => U::Float(*x),
        Node::Str(s) => U::Str(s),
        Node::Seq(_) => U::Seq,
        Node::Map(_) => U::Map,
    };
    de::Error::invalid_type(u, exp)
}

struct SeqDe<'de, 'c> {
    items: core::slice::Iter<'de, Node>,
    index: usize,
    chain: &'c Chain<'c>,
}

impl<'de> de::SeqAccess<'de> for SeqDe<'de, '_> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        let Some(node) = self.items.next() else {
            return Ok(None);
        };
        let chain = Chain::Index(self.chain, self.index);
        self.index += 1;
        seed.deserialize(NodeDe {
            node,
            chain: &chain,
        })
        .map(Some)
        .map_err(|e| e.at(&chain))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.items.len())
    }
}

struct MapDe<'de, 'c> {
    entries: core::slice::Iter<'de, (String, Node)>,
    value: Option<&'de (String, Node)>,
    chain: &'c Chain<'c>,
}

impl<'de> de::MapAccess<'de> for MapDe<'de, '_> {
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Error> {
        let Some(entry) = self.entries.next() else {
            return Ok(None);
        };
        self.value = Some(entry);
        // An error about the key itself (unknown field) names the key.
        let chain = Chain::Key(self.chain, &entry.0);
        seed.deserialize(de::value::BorrowedStrDeserializer::<Error>::new(&entry.0))
            .map(Some)
            .map_err(|e| e.at(&chain))
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Error> {
        let Some((key, node)) = self.value.take() else {
            return Err(de::Error::custom("a value without its key"));
        };
        let chain = Chain::Key(self.chain, key);
        seed.deserialize(NodeDe {
            node,
            chain: &chain,
        })
        .map_err(|e| e.at(&chain))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.entries.len())
    }
}

/// An externally tagged variant, `{variant: content}`.
struct EnumDe<'de, 'c> {
    key: &'de str,
    value: &'de Node,
    chain: &'c Chain<'c>,
}

impl<'de, 'c> de::EnumAccess<'de> for EnumDe<'de, 'c> {
    type Error = Error;
    type Variant = NodeDe<'de, 'c>;

    fn variant_seed<V: DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, Self::Variant), Error> {
        let v = seed.deserialize(de::value::BorrowedStrDeserializer::<Error>::new(self.key))?;
        Ok((
            v,
            NodeDe {
                node: self.value,
                chain: self.chain,
            },
        ))
    }
}

impl<'de> de::VariantAccess<'de> for NodeDe<'de, '_> {
    type Error = Error;

    fn unit_variant(self) -> Result<(), Error> {
        de::Deserialize::deserialize(self)
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, Error> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, v: V) -> Result<V::Value, Error> {
        self.deserialize_any(v)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        _fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_any(v)
    }
}

/// The byte range of the value at `path` in JSON `text` (already parsed
/// once, so well formed): where a refusal of the typed read points.
pub(super) fn json_span(text: &str, path: &[Seg]) -> Option<(usize, usize)> {
    let b = text.as_bytes();
    let mut at = ws(b, 0);
    for seg in path {
        match seg {
            Seg::Key(want) => {
                if b.get(at) != Some(&b'{') {
                    return None;
                }
                at = ws(b, at + 1);
                loop {
                    if b.get(at) != Some(&b'"') {
                        return None;
                    }
                    let end = skip(b, at)?;
                    let key: String = serde_json::from_str(&text[at..end]).ok()?;
                    at = ws(b, end);
                    if b.get(at) != Some(&b':') {
                        return None;
                    }
                    at = ws(b, at + 1);
                    if &key == want {
                        break;
                    }
                    at = ws(b, skip(b, at)?);
                    if b.get(at) != Some(&b',') {
                        return None;
                    }
                    at = ws(b, at + 1);
                }
            }
            Seg::Index(i) => {
                if b.get(at) != Some(&b'[') {
                    return None;
                }
                at = ws(b, at + 1);
                for _ in 0..*i {
                    at = ws(b, skip(b, at)?);
                    if b.get(at) != Some(&b',') {
                        return None;
                    }
                    at = ws(b, at + 1);
                }
            }
        }
    }
    Some((at, skip(b, at)?))
}

fn ws(b: &[u8], mut at: usize) -> usize {
    while matches!(b.get(at), Some(b' ' | b'\t' | b'\n' | b'\r')) {
        at += 1;
    }
    at
}

/// The end of the value starting at `at`.
fn skip(b: &[u8], at: usize) -> Option<usize> {
    match *b.get(at)? {
        b'"' => {
            let mut i = at + 1;
            loop {
                match *b.get(i)? {
                    b'\\' => i += 2,
                    b'"' => return Some(i + 1),
                    _ => i += 1,
                }
            }
        }
        b'{' | b'[' => {
            let mut depth = 0usize;
            let mut i = at;
            loop {
                match *b.get(i)? {
                    b'"' => {
                        i = skip(b, i)?;
                        continue;
                    }
                    b'{' | b'[' => depth += 1,
                    b'}' | b']' => {
                        depth -= 1;
                        if depth == 0 {
                            return Some(i + 1);
                        }
                    }
                    _ => {}
                }
                i += 1;
            }
        }
        _ => {
            let mut i = at;
            while !matches!(
                b.get(i),
                None | Some(b',' | b'}' | b']' | b' ' | b'\t' | b'\n' | b'\r')
            ) {
                i += 1;
            }
            Some(i)
        }
    }
}

/// The tree writes itself as a format's serializer would write the value
/// it came from: the writers (TOML, JSON) then carry one instance of
/// their serializer, for [`Node`], instead of one for each of the
/// schema's types.
impl ser::Serialize for Node {
    fn serialize<S: ser::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use ser::{SerializeMap, SerializeSeq};
        match self {
            Node::Null => s.serialize_none(),
            Node::Bool(b) => s.serialize_bool(*b),
            Node::I64(i) => s.serialize_i64(*i),
            Node::U64(u) => s.serialize_u64(*u),
            Node::F64(x) => s.serialize_f64(*x),
            Node::Str(v) => s.serialize_str(v),
            Node::Seq(items) => {
                let mut seq = s.serialize_seq(Some(items.len()))?;
                for item in items {
                    seq.serialize_element(item)?;
                }
                seq.end()
            }
            Node::Map(entries) => {
                let mut map = s.serialize_map(Some(entries.len()))?;
                for (k, v) in entries {
                    map.serialize_entry(k, v)?;
                }
                map.end()
            }
        }
    }
}

impl ser::Error for Error {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        <Self as de::Error>::custom(msg)
    }
}

/// Any serialisable value as a tree, fields in their order.
pub(super) fn to_node<T: ser::Serialize + ?Sized>(v: &T) -> Result<Node, Error> {
    v.serialize(NodeSer)
}

struct NodeSer;

/// A sequence or a table being written.
pub(super) struct Parts {
    items: Vec<Node>,
    entries: Vec<(String, Node)>,
    key: Option<String>,
}

impl Parts {
    fn new() -> Self {
        Self {
            items: Vec::new(),
            entries: Vec::new(),
            key: None,
        }
    }
}

fn unsupported(what: &str) -> Error {
    <Error as de::Error>::custom(format_args!("{what} cannot be written"))
}

impl ser::Serializer for NodeSer {
    type Ok = Node;
    type Error = Error;
    type SerializeSeq = Parts;
    type SerializeTuple = Parts;
    type SerializeTupleStruct = Parts;
    type SerializeTupleVariant = ser::Impossible<Node, Error>;
    type SerializeMap = Parts;
    type SerializeStruct = Parts;
    type SerializeStructVariant = ser::Impossible<Node, Error>;

    fn serialize_bool(self, v: bool) -> Result<Node, Error> {
        Ok(Node::Bool(v))
    }
    fn serialize_i8(self, v: i8) -> Result<Node, Error> {
        Ok(Node::I64(v.into()))
    }
    fn serialize_i16(self, v: i16) -> Result<Node, Error> {
        Ok(Node::I64(v.into()))
    }
    fn serialize_i32(self, v: i32) -> Result<Node, Error> {
        Ok(Node::I64(v.into()))
    }
    fn serialize_i64(self, v: i64) -> Result<Node, Error> {
        Ok(Node::I64(v))
    }
    fn serialize_u8(self, v: u8) -> Result<Node, Error> {
        Ok(Node::U64(v.into()))
    }
    fn serialize_u16(self, v: u16) -> Result<Node, Error> {
        Ok(Node::U64(v.into()))
    }
    fn serialize_u32(self, v: u32) -> Result<Node, Error> {
        Ok(Node::U64(v.into()))
    }
    fn serialize_u64(self, v: u64) -> Result<Node, Error> {
        Ok(Node::U64(v))
    }
    fn serialize_f32(self, _v: f32) -> Result<Node, Error> {
        // The schema has no f32 (serde_json would print it at f32 precision).
        Err(unsupported("an f32"))
    }
    fn serialize_f64(self, v: f64) -> Result<Node, Error> {
        Ok(Node::F64(v))
    }
    fn serialize_char(self, v: char) -> Result<Node, Error> {
        Ok(Node::Str(v.to_string()))
    }
    fn serialize_str(self, v: &str) -> Result<Node, Error> {
        Ok(Node::Str(v.to_owned()))
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<Node, Error> {
        Ok(Node::Seq(v.iter().map(|&b| Node::U64(b.into())).collect()))
    }
    fn serialize_none(self) -> Result<Node, Error> {
        Ok(Node::Null)
    }
    fn serialize_some<T: ser::Serialize + ?Sized>(self, v: &T) -> Result<Node, Error> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<Node, Error> {
        Ok(Node::Null)
    }
    fn serialize_unit_struct(self, _name: &'static str) -> Result<Node, Error> {
        Ok(Node::Null)
    }
    fn serialize_unit_variant(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
    ) -> Result<Node, Error> {
        Ok(Node::Str(variant.to_owned()))
    }
    fn serialize_newtype_struct<T: ser::Serialize + ?Sized>(
        self,
        _name: &'static str,
        v: &T,
    ) -> Result<Node, Error> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ser::Serialize + ?Sized>(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<Node, Error> {
        Ok(Node::Map(alloc::vec![(
            variant.to_owned(),
            v.serialize(self)?
        )]))
    }
    fn serialize_seq(self, _len: Option<usize>) -> Result<Parts, Error> {
        Ok(Parts::new())
    }
    fn serialize_tuple(self, _len: usize) -> Result<Parts, Error> {
        Ok(Parts::new())
    }
    fn serialize_tuple_struct(self, _name: &'static str, _len: usize) -> Result<Parts, Error> {
        Ok(Parts::new())
    }
    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(unsupported("a tuple variant"))
    }
    fn serialize_map(self, _len: Option<usize>) -> Result<Parts, Error> {
        Ok(Parts::new())
    }
    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Parts, Error> {
        Ok(Parts::new())
    }
    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(unsupported("a struct variant"))
    }
}

impl ser::SerializeSeq for Parts {
    type Ok = Node;
    type Error = Error;
    fn serialize_element<T: ser::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        self.items.push(v.serialize(NodeSer)?);
        Ok(())
    }
    fn end(self) -> Result<Node, Error> {
        Ok(Node::Seq(self.items))
    }
}

impl ser::SerializeTuple for Parts {
    type Ok = Node;
    type Error = Error;
    fn serialize_element<T: ser::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        ser::SerializeSeq::serialize_element(self, v)
    }
    fn end(self) -> Result<Node, Error> {
        ser::SerializeSeq::end(self)
    }
}

impl ser::SerializeTupleStruct for Parts {
    type Ok = Node;
    type Error = Error;
    fn serialize_field<T: ser::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        ser::SerializeSeq::serialize_element(self, v)
    }
    fn end(self) -> Result<Node, Error> {
        ser::SerializeSeq::end(self)
    }
}

impl ser::SerializeMap for Parts {
    type Ok = Node;
    type Error = Error;
    fn serialize_key<T: ser::Serialize + ?Sized>(&mut self, k: &T) -> Result<(), Error> {
        match k.serialize(NodeSer)? {
            Node::Str(s) => {
                self.key = Some(s);
                Ok(())
            }
            _ => Err(unsupported("a key that is not a string")),
        }
    }
    fn serialize_value<T: ser::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        let key = self
            .key
            .take()
            .ok_or_else(|| unsupported("a value without its key"))?;
        self.entries.push((key, v.serialize(NodeSer)?));
        Ok(())
    }
    fn end(self) -> Result<Node, Error> {
        Ok(Node::Map(self.entries))
    }
}

impl ser::SerializeStruct for Parts {
    type Ok = Node;
    type Error = Error;
    fn serialize_field<T: ser::Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Error> {
        self.entries.push((key.to_owned(), v.serialize(NodeSer)?));
        Ok(())
    }
    fn end(self) -> Result<Node, Error> {
        Ok(Node::Map(self.entries))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use crate::experiment::ExperimentFile;
    use alloc::string::ToString;

    /// A wrong type in JSON names its key path, and the line and column of
    /// the value's end, as serde_json's own typed reader did.
    #[test]
    fn json_type_error_names_key_and_place() {
        let e = ExperimentFile::from_json("{\"run\": {\"duration_s\": \"long\"}}").unwrap_err();
        assert_eq!(
            e.to_string(),
            "run.duration_s: invalid type: string \"long\", expected f64 at line 1 column 29"
        );
        let j = "{\n  \"stage\": {\"disturbance\": [{\"kind\": \"step\", \"at_s\": true}]}}";
        let e = ExperimentFile::from_json(j).unwrap_err();
        assert_eq!(
            e.to_string(),
            "stage.disturbance[0].at_s: invalid type: boolean `true`, expected f64 at line 2 column 57"
        );
        let e = ExperimentFile::from_json("{\"run\": {\"duration_s\": null}}").unwrap_err();
        assert!(
            e.to_string().contains("invalid type: null, expected f64"),
            "{e}"
        );
    }

    /// The tree keeps duplicate keys, so serde still refuses them.
    #[test]
    fn duplicate_json_key_refused() {
        let e = ExperimentFile::from_json("{\"run\": {\"duration_s\": 1.5, \"duration_s\": 2}}")
            .unwrap_err();
        assert_eq!(e.path(), "run", "{e}");
        assert!(
            e.to_string().contains("duplicate field `duration_s`"),
            "{e}"
        );
    }

    /// TOML and JSON refuse alike at the same key path.
    #[test]
    fn both_formats_name_the_same_path() {
        let t = "[[stage.disturbance]]\nkind = \"impulse\"\nat_s = \"a\"\n";
        let j = r#"{"stage": {"disturbance": [{"kind": "impulse", "at_s": "a"}]}}"#;
        for e in [
            ExperimentFile::from_toml(t).unwrap_err(),
            ExperimentFile::from_json(j).unwrap_err(),
        ] {
            assert_eq!(e.path(), "stage.disturbance[0].at_s", "{e}");
        }
        let e = ExperimentFile::from_toml("[stage]\npreset = 3\n").unwrap_err();
        assert_eq!(e.path(), "stage.preset", "{e}");
    }

    /// Writing through the tree gives the text the formats' own writers
    /// give for the file itself.
    #[test]
    fn tree_writers_match_the_typed_writers() {
        let files = [
            ExperimentFile::default(),
            ExperimentFile::from_toml(
                "[stage]\npreset = \"nominal\"\nseed = 7\nnoise_um = 0.01\nhysteresis = \"bouc-wen\"\n\
                 [stage.bouc_wen]\nalpha = 0.5\n\
                 [[stage.disturbance]]\nkind = \"impulse\"\nat_s = 1.0\namplitude_um = 0.5\n\
                 [[stage.disturbance]]\nkind = \"sine\"\nat_s = 0.2\namplitude_um = 0.1\nfrequency_hz = 3\n\
                 [reference]\nkind = \"samples\"\nvalues_um = [0, 1.5, 2, 1e-7]\n\
                 [controller]\nkind = \"pid\"\nkp = 0.1\nname = \"x\\ny\"\nlist = [1, 2.5]\n\
                 [controller.model]\na = [1.0, -0.5]\nb = [0.2]\n",
            )
            .unwrap(),
            ExperimentFile::from_json(
                r#"{"reference": {"kind": "multisine", "offset_um": 1, "component": [{"amplitude_um": 1, "frequency_hz": 2}, {"amplitude_um": 0.1, "frequency_hz": 20, "phase_rad": 3.141592653589793}]}, "stage": {"seed": 18446744073709551615}}"#,
            )
            .unwrap(),
        ];
        for f in &files {
            assert_eq!(f.to_toml(), toml::to_string(f).unwrap());
            assert_eq!(f.to_json(), serde_json::to_string_pretty(f).unwrap());
            assert_eq!(&ExperimentFile::from_toml(&f.to_toml()).unwrap(), f);
            assert_eq!(&ExperimentFile::from_json(&f.to_json()).unwrap(), f);
        }
    }
}
