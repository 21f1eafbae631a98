//! Escaping for the XML this crate writes (SVG drawings and plots, MJCF models): text and
//! attribute values, the five predefined entities.

/// `text` with `&`, `<`, `>`, `"` and `'` as entities, safe in element text and in
/// attribute values quoted either way.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_five_entities_are_escaped_and_the_rest_kept() {
        assert_eq!(super::escape(r#"a<b & "c" 'd'> é"#), "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt; é");
        assert_eq!(super::escape("&amp;"), "&amp;amp;");
    }
}
