//! ROS 2 topic and service names, resolved the way rcl does, and their DDS
//! topic and type names, so that any ROS 2 node (whatever its RMW) finds the
//! node's topics.
//!
//! Why not ros2-client's `Name::to_dds_name`: it joins a relative name to the
//! node namespace with an extra slash, so `leap/wrench` in namespace `/` became
//! the DDS topic `rt//leap/wrench`, which no ROS 2 node subscribes to. Here a
//! name is expanded to its fully qualified form first (rcl's
//! `rcl_expand_topic_name` and the ROS 2 design article "Topic and Service name
//! mapping to DDS"), validated (`rcl_validate_topic_name` before expansion,
//! `rmw_validate_full_topic_name` after), and only then mapped to DDS:
//!
//! | ROS name      | namespace `/`, node `my_node` | namespace `/my_ns`        |
//! |---------------|-------------------------------|---------------------------|
//! | `ping`        | `/ping`                       | `/my_ns/ping`             |
//! | `/ping`       | `/ping`                       | `/ping`                   |
//! | `~`           | `/my_node`                    | `/my_ns/my_node`          |
//! | `~/ping`      | `/my_node/ping`               | `/my_ns/my_node/ping`     |
//! | `{node}/ping` | `/my_node/ping`               | `/my_ns/my_node/ping`     |
//! | `{ns}/ping`   | `/ping`                       | `/my_ns/ping`             |
//!
//! A topic `/a/b` is the DDS topic `rt/a/b`; a service `/a/b` is the request
//! topic `rq/a/bRequest` and the reply topic `rr/a/bReply` (what rmw_fastrtps and
//! rmw_cyclonedds use). The DDS type of `pkg/msg/Type` is
//! `pkg::msg::dds_::Type_`, of a service `pkg/srv/Type` `pkg::srv::dds_::Type_Request_`
//! and `pkg::srv::dds_::Type_Response_`.

use ros2_client::{MessageTypeName, ServiceTypeName};
use thiserror::Error;

/// rmw's limit on a fully qualified topic name: 255 (DDS) minus 8 reserved for prefixes.
pub const TOPIC_MAX_NAME_LENGTH: usize = 255 - 8;
/// rmw's limit on a namespace: the topic limit less room for "/" and a one-letter name.
pub const NAMESPACE_MAX_LENGTH: usize = TOPIC_MAX_NAME_LENGTH - 2;
/// rmw's limit on a node name.
pub const NODE_NAME_MAX_LENGTH: usize = 255;

/// Why a name is not a valid ROS 2 name; each variant quotes the name and says what to fix.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum NameError {
    #[error("{what} is empty")]
    Empty { what: &'static str },
    #[error("{what} '{name}' ends with '/' (only the root namespace \"/\" may)")]
    EndsWithSlash { what: &'static str, name: String },
    #[error("{what} '{name}' has the character {ch:?} at byte {index}: only letters, digits, '_', '/' (and in topic names '~', '{{', '}}') are allowed")]
    BadChar {
        what: &'static str,
        name: String,
        ch: char,
        index: usize,
    },
    #[error("{what} '{name}' has a token starting with a digit at byte {index} (tokens must start with a letter or '_')")]
    TokenStartsWithDigit {
        what: &'static str,
        name: String,
        index: usize,
    },
    #[error("{what} '{name}' has an empty token ('//') at byte {index}")]
    RepeatedSlash {
        what: &'static str,
        name: String,
        index: usize,
    },
    #[error("{what} '{name}' must be absolute (start with '/')")]
    NotAbsolute { what: &'static str, name: String },
    #[error("topic name '{name}': '~' may only be the first character, alone or followed by '/' (byte {index})")]
    MisplacedTilde { name: String, index: usize },
    #[error("topic name '{name}': unbalanced or nested curly brace at byte {index}")]
    UnmatchedBrace { name: String, index: usize },
    #[error("topic name '{name}': unknown substitution '{{{key}}}' (known: {{node}}, {{ns}}, {{namespace}})")]
    UnknownSubstitution { name: String, key: String },
    #[error("topic name '{name}': substitution '{{{key}}}' must be letters, digits and '_', not starting with a digit")]
    BadSubstitution { name: String, key: String },
    #[error("{what} '{name}' is {len} characters long; the limit is {max}")]
    TooLong {
        what: &'static str,
        name: String,
        len: usize,
        max: usize,
    },
    #[error("ROS type name '{name}' is not of the form 'package/{kind}/Type'")]
    BadTypeName { name: String, kind: &'static str },
}

fn is_token_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Checks the tokens of an absolute name: what `rmw_validate_full_topic_name`
/// and `rmw_validate_namespace` check besides the length.
fn check_absolute(what: &'static str, name: &str, allow_root: bool) -> Result<(), NameError> {
    if name.is_empty() {
        return Err(NameError::Empty { what });
    }
    if !name.starts_with('/') {
        return Err(NameError::NotAbsolute {
            what,
            name: name.into(),
        });
    }
    if name == "/" {
        return if allow_root {
            Ok(())
        } else {
            Err(NameError::EndsWithSlash {
                what,
                name: name.into(),
            })
        };
    }
    if name.ends_with('/') {
        return Err(NameError::EndsWithSlash {
            what,
            name: name.into(),
        });
    }
    let bytes = name.as_bytes();
    for (i, c) in name.char_indices() {
        if !(is_token_char(c) || c == '/') {
            return Err(NameError::BadChar {
                what,
                name: name.into(),
                ch: c,
                index: i,
            });
        }
        if c == '/' && i + 1 < bytes.len() {
            if bytes[i + 1] == b'/' {
                return Err(NameError::RepeatedSlash {
                    what,
                    name: name.into(),
                    index: i + 1,
                });
            }
            if bytes[i + 1].is_ascii_digit() {
                return Err(NameError::TokenStartsWithDigit {
                    what,
                    name: name.into(),
                    index: i + 1,
                });
            }
        }
    }
    Ok(())
}

/// A node namespace as rmw accepts it: "/" or absolute tokens without a trailing slash.
pub fn validate_namespace(namespace: &str) -> Result<(), NameError> {
    check_absolute("namespace", namespace, true)?;
    if namespace.len() > NAMESPACE_MAX_LENGTH {
        return Err(NameError::TooLong {
            what: "namespace",
            name: namespace.into(),
            len: namespace.len(),
            max: NAMESPACE_MAX_LENGTH,
        });
    }
    Ok(())
}

/// A node name as rmw accepts it: letters, digits and '_', not starting with a digit.
pub fn validate_node_name(node_name: &str) -> Result<(), NameError> {
    let what = "node name";
    let Some(first) = node_name.chars().next() else {
        return Err(NameError::Empty { what });
    };
    if let Some((i, c)) = node_name.char_indices().find(|(_, c)| !is_token_char(*c)) {
        return Err(NameError::BadChar {
            what,
            name: node_name.into(),
            ch: c,
            index: i,
        });
    }
    if first.is_ascii_digit() {
        return Err(NameError::TokenStartsWithDigit {
            what,
            name: node_name.into(),
            index: 0,
        });
    }
    if node_name.len() > NODE_NAME_MAX_LENGTH {
        return Err(NameError::TooLong {
            what,
            name: node_name.into(),
            len: node_name.len(),
            max: NODE_NAME_MAX_LENGTH,
        });
    }
    Ok(())
}

/// `rcl_validate_topic_name`: the checks on a name before expansion.
pub fn validate_topic_name(name: &str) -> Result<(), NameError> {
    let what = "topic name";
    if name.is_empty() {
        return Err(NameError::Empty { what });
    }
    if name.ends_with('/') {
        return Err(NameError::EndsWithSlash {
            what,
            name: name.into(),
        });
    }
    let bytes = name.as_bytes();
    let mut brace_open: Option<usize> = None;
    for (i, c) in name.char_indices() {
        match c {
            '{' => {
                if brace_open.is_some() {
                    return Err(NameError::UnmatchedBrace {
                        name: name.into(),
                        index: i,
                    });
                }
                brace_open = Some(i);
            }
            '}' => {
                let Some(start) = brace_open.take() else {
                    return Err(NameError::UnmatchedBrace {
                        name: name.into(),
                        index: i,
                    });
                };
                let key = &name[start + 1..i];
                if key.is_empty()
                    || !key.chars().all(is_token_char)
                    || key.starts_with(|c: char| c.is_ascii_digit())
                {
                    return Err(NameError::BadSubstitution {
                        name: name.into(),
                        key: key.into(),
                    });
                }
            }
            '~' => {
                if i != 0 || (bytes.len() > 1 && bytes[1] != b'/') {
                    return Err(NameError::MisplacedTilde {
                        name: name.into(),
                        index: i,
                    });
                }
            }
            '/' => {}
            c if is_token_char(c) => {
                if brace_open.is_some() {
                    continue;
                }
                let token_start = i == 0 || bytes[i - 1] == b'/';
                if token_start && c.is_ascii_digit() {
                    return Err(NameError::TokenStartsWithDigit {
                        what,
                        name: name.into(),
                        index: i,
                    });
                }
            }
            c => {
                if brace_open.is_some() {
                    let start = brace_open.unwrap_or(0);
                    let end = name[start..].find('}').map_or(name.len(), |e| start + e);
                    return Err(NameError::BadSubstitution {
                        name: name.into(),
                        key: name[start + 1..end].into(),
                    });
                }
                return Err(NameError::BadChar {
                    what,
                    name: name.into(),
                    ch: c,
                    index: i,
                });
            }
        }
    }
    if let Some(start) = brace_open {
        return Err(NameError::UnmatchedBrace {
            name: name.into(),
            index: start,
        });
    }
    Ok(())
}

/// `rmw_validate_full_topic_name`: an expanded (fully qualified) topic or service name.
pub fn validate_full_topic_name(name: &str) -> Result<(), NameError> {
    check_absolute("fully qualified topic name", name, false)?;
    if name.len() > TOPIC_MAX_NAME_LENGTH {
        return Err(NameError::TooLong {
            what: "fully qualified topic name",
            name: name.into(),
            len: name.len(),
            max: TOPIC_MAX_NAME_LENGTH,
        });
    }
    Ok(())
}

/// `rcl_expand_topic_name` followed by `rmw_validate_full_topic_name`: the
/// fully qualified name of a topic or service `name` created by node
/// `node_name` in `namespace`. Substitutions: `{node}`, `{ns}` and `{namespace}`.
pub fn expand_topic_name(
    name: &str,
    node_name: &str,
    namespace: &str,
) -> Result<String, NameError> {
    validate_node_name(node_name)?;
    validate_namespace(namespace)?;
    validate_topic_name(name)?;
    // Private namespace: "~" is the node's fully qualified name.
    let node_fqn = if namespace == "/" {
        format!("/{node_name}")
    } else {
        format!("{namespace}/{node_name}")
    };
    let mut out = String::with_capacity(name.len() + node_fqn.len());
    let mut rest = name;
    if let Some(r) = rest.strip_prefix('~') {
        out.push_str(&node_fqn);
        rest = r;
    }
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = open
            + rest[open..]
                .find('}')
                .expect("validated: braces are balanced");
        let key = &rest[open + 1..close];
        match key {
            "node" => out.push_str(node_name),
            // The root namespace "/" followed by "/" would make an empty token.
            "ns" | "namespace" if namespace == "/" && rest[close + 1..].starts_with('/') => {}
            "ns" | "namespace" => out.push_str(namespace),
            _ => {
                return Err(NameError::UnknownSubstitution {
                    name: name.into(),
                    key: key.into(),
                })
            }
        }
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    let full = if out.starts_with('/') {
        out
    } else if namespace == "/" {
        format!("/{out}")
    } else {
        format!("{namespace}/{out}")
    };
    validate_full_topic_name(&full)?;
    Ok(full)
}

/// The DDS topic of a fully qualified ROS topic name: `rt` + name.
pub fn topic_dds_name(fully_qualified: &str) -> String {
    format!("rt{fully_qualified}")
}

/// The DDS request and reply topics of a fully qualified service name.
pub fn service_dds_names(fully_qualified: &str) -> (String, String) {
    (
        format!("rq{fully_qualified}Request"),
        format!("rr{fully_qualified}Reply"),
    )
}

/// Splits `package/kind/Type` (e.g. `geometry_msgs/msg/WrenchStamped`).
fn split_type<'a>(ros_type: &'a str, kind: &'static str) -> Result<(&'a str, &'a str), NameError> {
    let bad = || NameError::BadTypeName {
        name: ros_type.into(),
        kind,
    };
    let mut parts = ros_type.split('/');
    let (Some(pkg), Some(k), Some(ty), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(bad());
    };
    if k != kind || pkg.is_empty() || ty.is_empty() || !pkg.chars().all(is_token_char) {
        return Err(bad());
    }
    if !ty.chars().all(is_token_char) {
        return Err(bad());
    }
    Ok((pkg, ty))
}

/// The DDS type name of a message type, `pkg::msg::dds_::Type_`.
pub fn dds_message_type(ros_type: &str) -> Result<String, NameError> {
    let (pkg, ty) = split_type(ros_type, "msg")?;
    Ok(format!("{pkg}::msg::dds_::{ty}_"))
}

/// The DDS request and response type names of a service type.
pub fn dds_service_types(ros_type: &str) -> Result<(String, String), NameError> {
    let (pkg, ty) = split_type(ros_type, "srv")?;
    Ok((
        format!("{pkg}::srv::dds_::{ty}_Request_"),
        format!("{pkg}::srv::dds_::{ty}_Response_"),
    ))
}

/// ros2-client's handle for a message type (it builds the same DDS type name).
pub fn message_type_name(ros_type: &str) -> Result<MessageTypeName, NameError> {
    let (pkg, ty) = split_type(ros_type, "msg")?;
    Ok(MessageTypeName::new(pkg, ty))
}

/// ros2-client's handle for a service type.
pub fn service_type_name(ros_type: &str) -> Result<ServiceTypeName, NameError> {
    let (pkg, ty) = split_type(ros_type, "srv")?;
    Ok(ServiceTypeName::new(pkg, ty))
}

/// A fully qualified name as an absolute ros2-client `Name`, for the APIs
/// (services) that take one: an absolute `Name` maps to `rq/a/bRequest`
/// whatever the node namespace, so the DDS names equal [`service_dds_names`].
pub fn absolute_client_name(fully_qualified: &str) -> Result<ros2_client::Name, String> {
    let (ns, base) = fully_qualified
        .rsplit_once('/')
        .ok_or_else(|| format!("'{fully_qualified}' is not fully qualified"))?;
    let ns = if ns.is_empty() { "/" } else { ns };
    ros2_client::Name::new(ns, base).map_err(|e| {
        format!("'{fully_qualified}' is a valid ROS 2 name but ros2-client cannot use it ({e}); avoid repeated underscores")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ex(name: &str, node: &str, ns: &str) -> Result<String, NameError> {
        expand_topic_name(name, node, ns)
    }

    #[test]
    fn design_article_table() {
        for (input, root, my_ns) in [
            ("ping", "/ping", "/my_ns/ping"),
            ("/ping", "/ping", "/ping"),
            ("~", "/my_node", "/my_ns/my_node"),
            ("~/ping", "/my_node/ping", "/my_ns/my_node/ping"),
        ] {
            assert_eq!(ex(input, "my_node", "/").unwrap(), root, "{input} in /");
            assert_eq!(
                ex(input, "my_node", "/my_ns").unwrap(),
                my_ns,
                "{input} in /my_ns"
            );
        }
    }

    #[test]
    fn rcl_expand_cases() {
        // The cases of rcl's test_expand_topic_name (node "my_node", namespace "/my_ns").
        let ok = [
            ("/ping", "/ping"),
            ("ping", "/my_ns/ping"),
            ("ping/pong", "/my_ns/ping/pong"),
            ("~", "/my_ns/my_node"),
            ("~/ping", "/my_ns/my_node/ping"),
            ("{node}", "/my_ns/my_node"),
            ("{node}/ping", "/my_ns/my_node/ping"),
            ("{ns}", "/my_ns"),
            ("{ns}/ping", "/my_ns/ping"),
            ("{namespace}/ping", "/my_ns/ping"),
            ("{ns}/{node}/ping", "/my_ns/my_node/ping"),
            ("/{node}", "/my_node"),
            ("ping_{node}", "/my_ns/ping_my_node"),
            ("_hidden/ping", "/my_ns/_hidden/ping"),
        ];
        for (input, want) in ok {
            assert_eq!(ex(input, "my_node", "/my_ns").unwrap(), want, "{input}");
        }
        assert_eq!(ex("{ns}/ping", "my_node", "/").unwrap(), "/ping");
        assert_eq!(ex("{node}", "my_node", "/").unwrap(), "/my_node");
        assert_eq!(ex("a/b", "n", "/x/y").unwrap(), "/x/y/a/b");
    }

    #[test]
    fn the_reported_bug_is_gone() {
        let fq = ex("leap/wrench", "leap_wrench", "/").unwrap();
        assert_eq!(topic_dds_name(&fq), "rt/leap/wrench");
        let fq = ex("leap/wrench", "leap_wrench", "/ns1").unwrap();
        assert_eq!(topic_dds_name(&fq), "rt/ns1/leap/wrench");
        let fq = ex("ft_sensor/wrench", "leap_wrench", "/").unwrap();
        assert_eq!(topic_dds_name(&fq), "rt/ft_sensor/wrench");
        let fq = ex("leap/adapt", "leap_wrench", "/").unwrap();
        assert_eq!(
            service_dds_names(&fq),
            ("rq/leap/adaptRequest".into(), "rr/leap/adaptReply".into())
        );
        let fq = ex("/tf", "leap_wrench", "/ns1").unwrap();
        assert_eq!(topic_dds_name(&fq), "rt/tf");
    }

    #[test]
    fn invalid_names_are_rejected_with_the_reason() {
        let bad = [
            ("", "empty"),
            ("ping/", "ends with '/'"),
            ("/", "ends with '/'"),
            ("ping//pong", "empty token"),
            ("//ping", "empty token"),
            ("8ping", "starting with a digit"),
            ("ping/8pong", "starting with a digit"),
            ("/8ping", "starting with a digit"),
            ("ping pong", "character ' '"),
            ("ping-pong", "character '-'"),
            ("~ping", "'~' may only"),
            ("ping/~", "'~' may only"),
            ("ping/~/pong", "'~' may only"),
            ("{node", "curly brace"),
            ("node}", "curly brace"),
            ("{{node}}", "curly brace"),
            ("{1node}", "substitution"),
            ("{no-de}", "substitution"),
            ("{}", "substitution"),
            ("{unknown}/ping", "unknown substitution"),
        ];
        for (input, why) in bad {
            let e = ex(input, "my_node", "/my_ns").expect_err(input).to_string();
            assert!(e.contains(why), "'{input}': {e}");
            if !input.is_empty() {
                assert!(
                    e.contains(input),
                    "the error names the input '{input}': {e}"
                );
            }
        }
        let long = format!("/{}", "a".repeat(TOPIC_MAX_NAME_LENGTH));
        assert!(ex(&long, "n", "/")
            .unwrap_err()
            .to_string()
            .contains("limit"));
    }

    #[test]
    fn namespaces_and_node_names() {
        for ok in ["/", "/a", "/a/b_c", "/_x"] {
            validate_namespace(ok).unwrap();
        }
        for bad in ["", "a", "/a/", "//a", "/a//b", "/1a", "/a-b", "/a/~"] {
            assert!(validate_namespace(bad).is_err(), "{bad}");
        }
        assert!(ex("ping", "n", "ns")
            .unwrap_err()
            .to_string()
            .contains("absolute"));
        for ok in ["n", "_n", "leap_wrench", "a1"] {
            validate_node_name(ok).unwrap();
        }
        for bad in ["", "1n", "a/b", "a-b", "~"] {
            assert!(validate_node_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn dds_type_names_match_ros2_client_and_rmw() {
        for (ros, dds) in [
            (
                "geometry_msgs/msg/WrenchStamped",
                "geometry_msgs::msg::dds_::WrenchStamped_",
            ),
            ("tf2_msgs/msg/TFMessage", "tf2_msgs::msg::dds_::TFMessage_"),
            ("std_msgs/msg/String", "std_msgs::msg::dds_::String_"),
        ] {
            assert_eq!(dds_message_type(ros).unwrap(), dds);
            assert_eq!(message_type_name(ros).unwrap().dds_msg_type(), dds);
        }
        assert_eq!(
            dds_service_types("std_srvs/srv/Trigger").unwrap(),
            (
                "std_srvs::srv::dds_::Trigger_Request_".into(),
                "std_srvs::srv::dds_::Trigger_Response_".into()
            )
        );
        for bad in [
            "geometry_msgs/WrenchStamped",
            "a/msg/b/c",
            "/msg/X",
            "a/srv/X",
        ] {
            assert!(dds_message_type(bad).is_err(), "{bad}");
        }
        assert!(dds_service_types("std_srvs/msg/Trigger").is_err());
    }

    #[test]
    fn absolute_client_names_give_the_expected_dds_names() {
        // ros2-client maps an absolute Name to "rq" + "/" + tokens + suffix, whatever the node.
        let node = ros2_client::NodeName::new("/ns1", "n").unwrap();
        for fq in ["/leap/adapt", "/ns1/leap/adapt", "/adapt"] {
            let n = absolute_client_name(fq).unwrap();
            assert!(n.is_absolute());
            assert_eq!(
                n.to_dds_name("rq", &node, "Request"),
                service_dds_names(fq).0
            );
            assert_eq!(n.to_dds_name("rr", &node, "Reply"), service_dds_names(fq).1);
        }
        assert!(absolute_client_name("/a__b/c").is_err());
    }
}
