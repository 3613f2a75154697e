//! The one namespace of objects and lights, and their parent hierarchy:
//! every name unique and not empty, every parent a known name, no cycles
//! and no chain deeper than transform propagation follows.
//!
//! Names come from `format`'s `ObjectDef` and `LightDef`, claimed as
//! [`Builder::build`] checks each item; the parents are checked once every
//! name is known. Nothing goes on but the first error: the hierarchy
//! itself is spawned from the names by `spawn`.

use std::collections::HashMap;

use super::Builder;
use crate::scene::check::At;
use crate::scene::format::{LightDef, ObjectDef};
use crate::scene::{MAX_HIERARCHY_DEPTH, SceneError};

/// An object or a light, by its index in the file.
#[derive(Clone, Copy)]
pub(super) enum Node {
    Object(usize),
    Light(usize),
}

fn prev_kind(n: Node) -> &'static str {
    match n {
        Node::Object(_) => "an object",
        Node::Light(_) => "a light",
    }
}

fn duplicate(kind: &str) -> String {
    format!("duplicate name (already used by {kind})")
}

/// Checks an object's or light's `name` (not empty, not used by another
/// object or light) and claims it for `node`.
pub(super) fn claim(
    at: &At<'_>,
    names: &mut HashMap<String, Node>,
    name: &str,
    node: Node,
) -> Result<(), SceneError> {
    at.name_ok("name", name)?;
    if let Some(prev) = names.get(name) {
        return Err(at.err("name", format!("\"{name}\""), duplicate(prev_kind(*prev))));
    }
    names.insert(name.to_string(), node);
    Ok(())
}

impl Builder<'_> {
    /// Checks every `parent`: a known name, no cycle, no chain deeper than
    /// [`MAX_HIERARCHY_DEPTH`].
    pub(super) fn check_parents(
        &self,
        objects: &[ObjectDef],
        lights: &[LightDef],
        names: &HashMap<String, Node>,
    ) -> Result<(), SceneError> {
        let parent_of = |n: Node| -> Option<&String> {
            match n {
                Node::Object(i) => objects[i].parent.as_ref(),
                Node::Light(i) => lights[i].parent.as_ref(),
            }
        };
        let nodes = (0..objects.len())
            .map(|i| (Node::Object(i), &objects[i].name, "object"))
            .chain((0..lights.len()).map(|i| (Node::Light(i), &lights[i].name, "light")));
        for (node, name, kind) in nodes {
            let Some(parent) = parent_of(node) else {
                continue;
            };
            let at = self.at(format!("{kind} \"{name}\""));
            let shown = format!("\"{parent}\"");
            if !names.contains_key(parent) {
                return Err(at.err("parent", shown, "no object or light has this name"));
            }
            let mut chain = vec![name.as_str()];
            let mut cur = parent;
            loop {
                chain.push(cur.as_str());
                if cur == name {
                    return Err(at.err(
                        "parent",
                        shown,
                        format!("parent cycle: {}", chain.join(" -> ")),
                    ));
                }
                if chain[1..chain.len() - 1].contains(&cur.as_str()) {
                    // A cycle above this node, not through it: reported when
                    // one of its members is visited.
                    break;
                }
                if chain.len() > MAX_HIERARCHY_DEPTH + 1 {
                    return Err(at.err(
                        "parent",
                        shown,
                        format!("parent chain deeper than {MAX_HIERARCHY_DEPTH}"),
                    ));
                }
                // Every parent name on the chain is known: checked above for
                // the first, and for the rest when their own node is visited
                // (an unknown one ends the walk here and errors there).
                match names.get(cur).and_then(|&n| parent_of(n)) {
                    Some(next) if names.contains_key(next) => cur = next,
                    _ => break,
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::scene::MAX_HIERARCHY_DEPTH;
    use crate::scene::test_support::*;

    #[test]
    fn rejects_unknown_parent() {
        let m = assert_invalid(
            &object("mesh: Cube(size: 1), parent: \"nobody\""),
            OBJ,
            "parent",
        );
        assert!(m.contains("\"nobody\""), "{m}");
        assert_invalid(&light("kind: Point, parent: \"nobody\""), LIGHT, "parent");
    }

    #[test]
    fn rejects_duplicate_names() {
        let text = "Scene(objects: [(name: \"obj\", mesh: Cube(size: 1)), (name: \"obj\", mesh: Cube(size: 2))])";
        assert_invalid(text, OBJ, "name");
        let text = "Scene(objects: [(name: \"lamp\", mesh: Cube(size: 1))], lights: [(name: \"lamp\", kind: Point)])";
        assert_invalid(text, LIGHT, "name");
        let text = "Scene(materials: { \"mat\": (), \"mat\": (shininess: 2) })";
        assert_invalid(text, MAT, "name");
    }

    #[test]
    fn rejects_parent_cycles() {
        let text = "Scene(objects: [\
            (name: \"a\", mesh: Cube(size: 1), parent: \"c\"), \
            (name: \"b\", mesh: Cube(size: 1), parent: \"a\"), \
            (name: \"c\", mesh: Cube(size: 1), parent: \"b\")])";
        let m = assert_invalid(text, "object \"a\"", "parent");
        assert!(m.contains("cycle: a -> c -> b -> a"), "{m}");
        assert_invalid(
            &object("mesh: Cube(size: 1), parent: \"obj\""),
            OBJ,
            "parent",
        );
        let text = "Scene(objects: [(name: \"o\", mesh: Cube(size: 1), parent: \"l\")], \
                    lights: [(name: \"l\", kind: Point, parent: \"o\")])";
        assert_invalid(text, "object \"o\"", "parent");
        // A cycle above a node is reported on a member of the cycle.
        let text = "Scene(objects: [\
            (name: \"leaf\", mesh: Cube(size: 1), parent: \"x\"), \
            (name: \"x\", mesh: Cube(size: 1), parent: \"y\"), \
            (name: \"y\", mesh: Cube(size: 1), parent: \"x\")])";
        let m = assert_invalid(text, "object \"x\"", "parent");
        assert!(m.contains("cycle: x -> y -> x"), "{m}");
    }

    #[test]
    fn rejects_hierarchies_deeper_than_propagation_follows() {
        let deep = |n: usize| {
            let mut objects = vec!["(name: \"o0\", mesh: Cube(size: 1))".to_string()];
            for i in 1..=n {
                objects.push(format!(
                    "(name: \"o{i}\", mesh: Cube(size: 1), parent: \"o{}\")",
                    i - 1
                ));
            }
            format!("Scene(objects: [{}])", objects.join(", "))
        };
        assert!(parse(&deep(MAX_HIERARCHY_DEPTH)).is_ok());
        let m = assert_invalid(
            &deep(MAX_HIERARCHY_DEPTH + 1),
            &format!("object \"o{}\"", MAX_HIERARCHY_DEPTH + 1),
            "parent",
        );
        assert!(m.contains("deeper"), "{m}");
    }
}
