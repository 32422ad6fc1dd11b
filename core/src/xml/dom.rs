//! A small element tree over quick-xml's pull reader: names without prefixes, attributes,
//! text with entities resolved, and each element's byte span in the source so unknown parts
//! (Geometry, Thermal, extra Material fields) can be carried through verbatim.

use quick_xml::escape::resolve_predefined_entity;
use quick_xml::events::{BytesStart, Event};
use quick_xml::{Reader, XmlVersion};

#[derive(Debug, Clone)]
pub(crate) struct Element {
    pub name: String,
    pub attrs: Vec<(String, String)>,
    pub children: Vec<Element>,
    /// Text directly inside this element (all text nodes joined), entities resolved.
    pub text: String,
    /// Byte offset of the text's first chunk (for errors inside number lists).
    pub text_offset: usize,
    /// Byte span of the whole element, `<` to `>`.
    pub span: (usize, usize),
}

impl Element {
    pub fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }
    pub fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> + 'a {
        self.children.iter().filter(move |c| c.name == name)
    }
    pub fn attr(&self, name: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }
    /// Trimmed text of a child, if present.
    pub fn child_text(&self, name: &str) -> Option<&str> {
        self.child(name).map(|c| c.text.trim())
    }
}

/// A malformed document, at a byte offset.
#[derive(Debug, Clone)]
pub(crate) struct DomError {
    pub offset: usize,
    pub message: String,
}

fn local(name: &str) -> String {
    match name.rfind(':') {
        Some(i) => name[i + 1..].to_string(),
        None => name.to_string(),
    }
}

fn open(e: &BytesStart<'_>, start: usize) -> Result<Element, DomError> {
    let mut attrs = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|err| DomError {
            offset: start,
            message: format!("bad attribute: {err}"),
        })?;
        let value = a
            .normalized_value(XmlVersion::Implicit1_0)
            .map_err(|err| DomError {
                offset: start,
                message: format!("bad attribute value: {err}"),
            })?;
        attrs.push((local(a.key.as_ref()), value.into_owned()));
    }
    Ok(Element {
        name: local(e.name().as_ref()),
        attrs,
        children: Vec::new(),
        text: String::new(),
        text_offset: 0,
        span: (start, start),
    })
}

/// Parses a whole document and returns its root element and the comments before it.
pub(crate) fn parse(text: &str) -> Result<(Element, Vec<String>), DomError> {
    let mut reader = Reader::from_str(text);
    let mut stack: Vec<Element> = Vec::new();
    let mut prolog_comments = Vec::new();
    let mut root = None;
    loop {
        let before = reader.buffer_position() as usize;
        let event = reader.read_event().map_err(|e| DomError {
            offset: reader.error_position() as usize,
            message: e.to_string(),
        })?;
        let after = reader.buffer_position() as usize;
        match event {
            Event::Start(e) => {
                if root.is_some() {
                    return Err(DomError {
                        offset: before,
                        message: "a second root element".into(),
                    });
                }
                stack.push(open(&e, before)?);
            }
            Event::Empty(e) => {
                let mut el = open(&e, before)?;
                el.span = (before, after);
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None if root.is_none() => root = Some(el),
                    None => {
                        return Err(DomError {
                            offset: before,
                            message: "a second root element".into(),
                        });
                    }
                }
            }
            Event::End(_) => {
                let mut el = stack.pop().ok_or(DomError {
                    offset: before,
                    message: "closing tag without an opening one".into(),
                })?;
                el.span.1 = after;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => root = Some(el),
                }
            }
            Event::Text(t) => {
                if let Some(el) = stack.last_mut() {
                    let s = t.xml10_content();
                    if el.text.is_empty() {
                        el.text_offset = before;
                    }
                    el.text.push_str(&s);
                } else if !t.xml10_content().trim().is_empty() {
                    return Err(DomError {
                        offset: before,
                        message: "text outside the root element".into(),
                    });
                }
            }
            Event::CData(t) => {
                if let Some(el) = stack.last_mut() {
                    if el.text.is_empty() {
                        el.text_offset = before;
                    }
                    el.text.push_str(&t.into_inner());
                }
            }
            Event::GeneralRef(r) => {
                let resolved = match r.resolve_char_ref() {
                    Ok(Some(c)) => c.to_string(),
                    _ => {
                        let name = r.into_inner();
                        resolve_predefined_entity(&name)
                            .map(str::to_string)
                            .ok_or(DomError {
                                offset: before,
                                message: format!("unknown entity &{name};"),
                            })?
                    }
                };
                if let Some(el) = stack.last_mut() {
                    el.text.push_str(&resolved);
                }
            }
            Event::Comment(c) => {
                if stack.is_empty() && root.is_none() {
                    prolog_comments.push(c.into_inner().trim().to_string());
                }
            }
            Event::Eof => break,
            Event::Decl(_) | Event::PI(_) | Event::DocType(_) => {}
        }
    }
    if let Some(open) = stack.last() {
        return Err(DomError {
            offset: text.len(),
            message: format!("the document ends inside <{}>", open.name),
        });
    }
    let root = root.ok_or(DomError {
        offset: 0,
        message: "no root element".into(),
    })?;
    Ok((root, prolog_comments))
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let col = offset
        - before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1)
        + 1;
    (line, col)
}
