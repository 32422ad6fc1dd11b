//! The tensor-tree text grammar inside `ScatteringData` (Radiance `bsdf_t.c` `load_tree`,
//! `rttree_reduce.c` `print_tree`):
//!
//! ```text
//! node := '{' ( node{2^rank} | number{2^(rank L)} ) '}' [',']
//! ```
//! Numbers are separated by whitespace or commas. Anything after the root is an error.

use super::{Node, Rank, TensorTree};
use crate::numbers::{is_separator, push_number_f32};

/// Where and why a tree text is malformed; `offset` is a byte offset into the text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("byte {offset}: {message}")]
pub struct TreeParseError {
    pub offset: usize,
    pub message: String,
}

struct Parser<'a> {
    text: &'a str,
    pos: usize,
    rank: Rank,
}

impl Parser<'_> {
    fn err<T>(&self, message: impl Into<String>) -> Result<T, TreeParseError> {
        Err(TreeParseError {
            offset: self.pos,
            message: message.into(),
        })
    }

    fn skip_separators(&mut self) {
        let b = self.text.as_bytes();
        while self.pos < b.len() && is_separator(b[self.pos]) {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_separators();
        self.text.as_bytes().get(self.pos).copied()
    }

    fn node(&mut self, depth: usize) -> Result<Node, TreeParseError> {
        if depth > 24 {
            return self.err("tree deeper than 24 levels");
        }
        match self.peek() {
            Some(b'{') => self.pos += 1,
            Some(_) => return self.err("expected '{'"),
            None => return self.err("the tree ends before its root is closed"),
        }
        let node = if self.peek() == Some(b'{') {
            let mut children = Vec::with_capacity(self.rank.children());
            while self.peek() == Some(b'{') {
                children.push(self.node(depth + 1)?);
            }
            if children.len() != self.rank.children() {
                return self.err(format!(
                    "a branch has {} children; rank {} needs {}",
                    children.len(),
                    self.rank.dims(),
                    self.rank.children()
                ));
            }
            Node::Branch(children)
        } else {
            let start = self.pos;
            let mut values = Vec::new();
            let b = self.text.as_bytes();
            loop {
                self.skip_separators();
                match b.get(self.pos) {
                    None => return self.err("the tree ends inside a leaf"),
                    Some(b'}') | Some(b'{') => break,
                    Some(_) => {
                        let t0 = self.pos;
                        while self.pos < b.len()
                            && !is_separator(b[self.pos])
                            && b[self.pos] != b'}'
                            && b[self.pos] != b'{'
                        {
                            self.pos += 1;
                        }
                        match self.text[t0..self.pos].parse::<f64>() {
                            Ok(v) => values.push(v as f32),
                            Err(_) => {
                                let found = self.text[t0..self.pos].to_string();
                                self.pos = t0;
                                return self.err(format!("expected a number, found {found:?}"));
                            }
                        }
                    }
                }
            }
            let log2_res = leaf_log2_res(values.len(), self.rank);
            match log2_res {
                Some(l) => Node::Leaf {
                    log2_res: l,
                    values: values.into(),
                },
                None => {
                    self.pos = start;
                    return self.err(format!(
                        "a leaf has {} values; rank {} needs 2^({} L) for some L (1, {}, {}, ...)",
                        values.len(),
                        self.rank.dims(),
                        self.rank.dims(),
                        1 << self.rank.dims(),
                        1 << (2 * self.rank.dims())
                    ));
                }
            }
        };
        match self.peek() {
            Some(b'}') => self.pos += 1,
            _ => return self.err("expected '}'"),
        }
        Ok(node)
    }
}

fn leaf_log2_res(n: usize, rank: Rank) -> Option<u8> {
    (0u8..=16).find(|&l| 1usize.checked_shl(rank.dims() as u32 * l as u32) == Some(n))
}

impl TensorTree {
    /// Parses the text of one `ScatteringData` element.
    pub fn parse(text: &str, rank: Rank) -> Result<TensorTree, TreeParseError> {
        let mut p = Parser { text, pos: 0, rank };
        let root = p.node(0)?;
        if p.peek().is_some() {
            return p.err("characters after the end of the tree");
        }
        Ok(TensorTree { rank, root })
    }

    /// Appends the tree text: a branch is `{`, its children one per line, `}`; a leaf is its
    /// values on one line. No indentation: it would be a fifth of a large file.
    pub fn write_text(&self, out: &mut String) {
        self.write_text_with(out, &mut |_| {});
    }

    /// As [`TensorTree::write_text`], calling `after_node` after each node's text, so a caller
    /// can move the text out as it grows instead of holding the whole tree's text.
    pub fn write_text_with(&self, out: &mut String, after_node: &mut dyn FnMut(&mut String)) {
        fn go(n: &Node, out: &mut String, after: &mut dyn FnMut(&mut String)) {
            match n {
                Node::Branch(children) => {
                    out.push_str("{\n");
                    for c in children {
                        go(c, out, after);
                    }
                    out.push_str("}\n");
                }
                Node::Leaf { values, .. } => {
                    out.push('{');
                    for v in values {
                        out.push(' ');
                        push_number_f32(out, *v);
                    }
                    out.push_str(" }\n");
                }
            }
            after(out);
        }
        go(&self.root, out, after_node);
    }

    pub fn to_text(&self) -> String {
        let mut s = String::new();
        self.write_text(&mut s);
        s
    }
}
