//! From a dotted key path to the line of the file that set it, and from a
//! byte offset (a toml error's span) back to the key path, so that every config
//! error names both the key and the line.

use std::ops::Range;
use std::path::Path;

use toml::Spanned;
use toml::de::{DeTable, DeValue};

use super::Problem;

/// The parsed TOML document with the span of every key and value.
pub(crate) struct Document<'a> {
    root: DeTable<'a>,
}

impl<'a> Document<'a> {
    /// Parses the text; a syntax error comes back as a located [`Problem`].
    pub(crate) fn parse(text: &'a str) -> Result<Self, Problem> {
        match DeTable::parse(text) {
            Ok(root) => Ok(Document {
                root: root.into_inner(),
            }),
            Err(e) => Err(Problem {
                key: String::new(),
                message: e.message().trim().to_string(),
                span: e.span(),
            }),
        }
    }

    /// A deserialisation error (unknown key, wrong type, bad enum value) as a
    /// [`Problem`] naming the key under the error's span.
    pub(crate) fn problem_from_toml(&self, e: &toml::de::Error) -> Problem {
        let key = e
            .span()
            .and_then(|s| key_at(&self.root, s.start, &mut Vec::new()))
            .map(|p| p.join("."))
            .unwrap_or_default();
        Problem {
            key,
            message: e.message().trim().to_string(),
            span: e.span(),
        }
    }

    /// The span of the key at `path` (dotted, with `[i]` for array items); if
    /// the key is absent, the span of its nearest present parent.
    pub(crate) fn span_of(&self, path: &str) -> Option<Range<usize>> {
        let mut table = &self.root;
        let mut best = None;
        for seg in path.split('.') {
            let (name, index) = split_index(seg);
            let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == name) else {
                return best;
            };
            best = Some(k.span());
            let mut value: &Spanned<DeValue> = v;
            if let Some(i) = index {
                match value.get_ref() {
                    DeValue::Array(a) => match a.into_iter().nth(i) {
                        Some(item) => {
                            best = Some(item.span());
                            value = item;
                        }
                        None => return best,
                    },
                    _ => return best,
                }
            }
            match value.get_ref() {
                DeValue::Table(t) => table = t,
                _ => return best,
            }
        }
        best
    }
}

impl Document<'_> {
    /// A top-level array's items: for each, whether it is a number (integer
    /// or float) and its span; `None` when `key` is absent or not an array.
    pub(crate) fn top_array(&self, key: &str) -> Option<Vec<(bool, Range<usize>)>> {
        let (_, v) = self
            .root
            .iter()
            .find(|(k, _)| k.get_ref().as_ref() == key)?;
        match v.get_ref() {
            DeValue::Array(a) => Some(
                a.into_iter()
                    .map(|item| {
                        let number =
                            matches!(item.get_ref(), DeValue::Integer(_) | DeValue::Float(_));
                        (number, item.span())
                    })
                    .collect(),
            ),
            _ => None,
        }
    }
}

fn split_index(seg: &str) -> (&str, Option<usize>) {
    match seg.strip_suffix(']').and_then(|s| s.split_once('[')) {
        Some((name, i)) => (name, i.parse().ok()),
        None => (seg, None),
    }
}

/// The deepest key path whose key or value span holds `offset`. Container
/// spans are not trusted to cover their bodies (a `[table]` header's span is
/// the header), so every table is searched.
fn key_at(table: &DeTable, offset: usize, path: &mut Vec<String>) -> Option<Vec<String>> {
    for (k, v) in table.iter() {
        path.push(k.get_ref().to_string());
        if k.span().contains(&offset) {
            return Some(path.clone());
        }
        match v.get_ref() {
            DeValue::Table(t) => {
                if let Some(p) = key_at(t, offset, path) {
                    return Some(p);
                }
                if v.span().contains(&offset) {
                    return Some(path.clone());
                }
            }
            DeValue::Array(a) => {
                for (i, item) in a.into_iter().enumerate() {
                    if let DeValue::Table(t) = item.get_ref()
                        && let Some(p) = key_at(t, offset, path)
                    {
                        return Some(p);
                    }
                    if item.span().contains(&offset) {
                        let last = path.last_mut().expect("pushed above");
                        last.push_str(&format!("[{i}]"));
                        return Some(path.clone());
                    }
                }
                if v.span().contains(&offset) {
                    return Some(path.clone());
                }
            }
            _ => {
                if v.span().contains(&offset) {
                    return Some(path.clone());
                }
            }
        }
        path.pop();
    }
    None
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = before[line_start..].chars().count() + 1;
    (line, col)
}

/// `FILE:LINE: key: message` (with `:COL` when the error has an exact span,
/// without a line when the key is nowhere in the file).
pub(crate) fn format_problem(
    origin: &Path,
    text: &str,
    doc: Option<&Document>,
    p: &Problem,
) -> String {
    let origin = origin.display();
    let key = if p.key.is_empty() {
        String::new()
    } else {
        format!(" {}:", p.key)
    };
    let message = &p.message;
    if let Some(span) = &p.span {
        let (line, col) = line_col(text, span.start);
        return format!("{origin}:{line}:{col}:{key} {message}");
    }
    match doc.and_then(|d| d.span_of(&p.key)) {
        Some(span) => {
            let (line, _) = line_col(text, span.start);
            format!("{origin}:{line}:{key} {message}")
        }
        None => format!("{origin}:{key} {message}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "\
# comment
[device]
bus = \"spi\"
drdy_gpio = { chip = \"/dev/gpiochip0\", line = 25 }

[acquire]
cpu_affinity = [1,
  2]
";

    #[test]
    fn keys_are_found_on_their_lines() {
        let d = Document::parse(TEXT).unwrap();
        let line = |k: &str| d.span_of(k).map(|s| line_col(TEXT, s.start).0);
        assert_eq!(line("device.bus"), Some(3));
        assert_eq!(line("device.drdy_gpio.line"), Some(4));
        assert_eq!(line("acquire.cpu_affinity[1]"), Some(8));
        assert_eq!(line("acquire"), Some(6));
    }

    #[test]
    fn an_absent_key_points_at_its_table() {
        let d = Document::parse(TEXT).unwrap();
        let s = d.span_of("device.path").unwrap();
        assert_eq!(line_col(TEXT, s.start).0, 2);
        assert_eq!(d.span_of("publish.service_prefix"), None);
    }

    #[test]
    fn an_offset_maps_back_to_its_key_path() {
        let d = Document::parse(TEXT).unwrap();
        let at = |needle: &str| {
            let off = TEXT.find(needle).unwrap();
            key_at(&d.root, off, &mut Vec::new()).map(|p| p.join("."))
        };
        assert_eq!(at("\"spi\"").as_deref(), Some("device.bus"));
        assert_eq!(at("25").as_deref(), Some("device.drdy_gpio.line"));
        assert_eq!(at("2]").as_deref(), Some("acquire.cpu_affinity[1]"));
        assert_eq!(at("# comment"), None);
    }

    #[test]
    fn line_and_column_are_one_based() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("é\nx", 3), (2, 1));
    }

    #[test]
    fn a_syntax_error_is_located() {
        let p = match Document::parse("[device]\nbus = = 1\n") {
            Err(p) => p,
            Ok(_) => panic!("parsed bad toml"),
        };
        assert!(p.span.is_some(), "{}", p.message);
    }
}
