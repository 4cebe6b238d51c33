//! Edits of scene-file text that keep the rest of the file (comments, order) as it was: the
//! benchmarks' configuration variants and `knead model identify --out`.

/// Replaces `key = …` in `[section]` (or appends it there).
pub fn set_key(text: &str, section: &str, key: &str, value: &str) -> String {
    let mut out = String::new();
    let mut inside = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            if inside && !done {
                out.push_str(&format!("{key} = {value}\n"));
                done = true;
            }
            inside = t == format!("[{section}]");
        }
        if inside && t.split('=').next().map(str::trim) == Some(key) {
            out.push_str(&format!("{key} = {value}\n"));
            done = true;
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    if inside && !done {
        out.push_str(&format!("{key} = {value}\n"));
    }
    out
}
