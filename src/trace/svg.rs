//! Hand traces as SVG, as Inkscape, Illustrator or Affinity export them: one open `<path>` (or
//! `<line>` / `<polyline>`) per branch, drawn from base to tip.
//!
//! `usvg` resolves what an SVG can express (units, `viewBox`, nested transforms, CSS, `<use>`,
//! relative and absolute commands, arcs) and `kurbo` flattens the curves (to 0.02 px). Names and
//! parents come from the XML itself (through `roxmltree`, which `usvg` parses with):
//! - the branch name is the path's `inkscape:label`, else its `id`, else its position: a path
//!   without either (Illustrator leaves unnamed paths so) is named `path-N-line-L`, the N-th
//!   branch element of the document, on line L;
//! - the parent is the branch named by a `data-parent` attribute, else group nesting: the first
//!   path directly inside the nearest enclosing `<g>` that does not start with this path;
//!   top-level paths are roots.
//!
//! A DOCTYPE with an internal subset (entities, as Illustrator and old Inkscape write) is read;
//! nothing external is ever fetched (an external entity stays undefined, and using it is an
//! error). Documents nesting elements deeper than [`MAX_DEPTH`] are refused before parsing.
//!
//! Coordinates map to the painting's pixels through the `<image>` element when the document has
//! exactly one (the painting placed in the drawing; its pixel grid is the painting's), else by
//! scaling the document's size to the painting's. No file is read: an `<image>`'s link only
//! stands for the painting.
//!
//! Closed paths and shapes (`<rect>`, `<circle>`, `<ellipse>`, `<polygon>`, a `Z` command) and
//! `<text>` are not branches: an error names the element and its line, or, with
//! [`SvgOptions::ignore_closed`], they are skipped and listed. Paths with several subpaths are
//! refused.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::document::{TraceBranch, TraceDocument};
use super::spline::Vec2;

const SVG_NAMESPACE: &str = "http://www.w3.org/2000/svg";
const INKSCAPE_NAMESPACE: &str = "http://www.inkscape.org/namespaces/inkscape";
/// Affinity Designer writes layer names as `serif:id`.
const SERIF_NAMESPACE: &str = "http://www.serif.com/";

/// Flattening tolerance, pixels of the painting.
const TOLERANCE: f64 = 0.02;
/// Spacing of the points taken from a flattened curve, pixels.
const SPACING: f64 = 1.0;
/// Deepest element nesting read. Drawing tools nest a few dozen levels at most; refusing deeper
/// documents before parsing keeps the work linear in the file's size.
pub const MAX_DEPTH: usize = 256;
/// Prefix of the ids given to branch elements that have none.
const POSITION_ID_PREFIX: &str = "sprig-position-";

/// How an SVG trace is read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SvgOptions {
    /// Skip closed paths, shapes and text (listed in [`SvgTrace::ignored`]) instead of refusing.
    pub ignore_closed: bool,
}

/// An SVG trace read: the document, and the elements skipped with `ignore_closed`, each
/// described with its line (`<rect id="r"> on line 4`).
#[derive(Debug, Clone)]
pub struct SvgTrace {
    pub document: TraceDocument,
    pub ignored: Vec<String>,
}

/// Reads an SVG trace into a trace document (validated by the caller like a JSON one).
pub fn read_svg(bytes: &[u8], file: &str, image_size: [u32; 2]) -> Result<TraceDocument, String> {
    read_svg_with(bytes, file, image_size, SvgOptions::default()).map(|trace| trace.document)
}

/// [`read_svg`] with options, also listing what was ignored.
pub fn read_svg_with(bytes: &[u8], file: &str, image_size: [u32; 2], options: SvgOptions) -> Result<SvgTrace, String> {
    let text = std::str::from_utf8(bytes)
        .map_err(|_| format!("{file}: not UTF-8 text (compressed .svgz is not supported)"))?;
    check_depth(text).map_err(|problem| format!("{file}: {problem}"))?;
    // Branch elements without an id get one naming their position, so usvg's paths can be
    // matched to them; the text is parsed again with those ids written in.
    let positioned = with_position_ids(&parse_xml(text, file)?, text);
    let text = positioned.as_deref().unwrap_or(text);
    let xml = parse_xml(text, file)?;
    let facts = xml_facts(&xml, file, options)?;

    let mut usvg_options = usvg::Options::default();
    let painting_header = Arc::new(png_header(image_size));
    let header = painting_header.clone();
    usvg_options.image_href_resolver = usvg::ImageHrefResolver {
        resolve_data: usvg::ImageHrefResolver::default_data_resolver(),
        // A linked file stands for the painting: same pixel grid, never read.
        resolve_string: Box::new(move |_, _| Some(usvg::ImageKind::PNG(header.clone()))),
    };
    let tree =
        usvg::Tree::from_xmltree(&xml, &usvg_options).map_err(|error| format!("{file}: not a valid SVG: {error}"))?;

    let mut images = Vec::new();
    let mut paths = Vec::new();
    collect(tree.root(), &mut images, &mut paths);
    let frame = match images.as_slice() {
        [image] => {
            let size = image.size();
            let inverse = image
                .abs_transform()
                .invert()
                .ok_or_else(|| format!("{file}: the <image> has a degenerate transform"))?;
            let scale = [
                f64::from(image_size[0]) / f64::from(size.width()),
                f64::from(image_size[1]) / f64::from(size.height()),
            ];
            Frame { inverse, scale }
        }
        [] => {
            let size = tree.size();
            Frame {
                inverse: usvg::Transform::identity(),
                scale: [
                    f64::from(image_size[0]) / f64::from(size.width()),
                    f64::from(image_size[1]) / f64::from(size.height()),
                ],
            }
        }
        _ => return Err(format!("{file}: the drawing has {} <image> elements; keep only the painting", images.len())),
    };

    let mut branches = Vec::new();
    let mut ignored: Vec<(usize, String)> = facts.skipped.clone();
    let drawn: std::collections::BTreeSet<&str> = paths.iter().map(|path| path.id()).collect();
    // usvg drops paths with no length; a branch drawn that way is a mistake worth naming.
    for (id, fact) in &facts.branches {
        if !drawn.contains(id.as_str()) && fact.distinct_points < 2 {
            return Err(format!(
                "{file}: branch {:?} ({}) is empty or a single point; a branch needs two distinct points, base to tip",
                fact.name, fact.element
            ));
        }
    }
    // Every path's length comes out of one budget, checked before its points are taken.
    let mut length_left = super::document::TraceLimits::for_painting(image_size).max_length;
    for path in paths {
        let id = path.id();
        let Some(fact) = facts.branches.get(id) else { continue }; // a shape, or generated by usvg (markers)
        match flatten(path, &frame, &mut length_left) {
            Ok(points) => branches.push((id.to_string(), fact.name.clone(), points)),
            Err(Problem::Closed) if options.ignore_closed => {
                ignored.push((fact.line, format!("{} (a closed path)", fact.element)));
            }
            Err(problem) => {
                return Err(format!("{file}: branch {:?} ({}): {}", fact.name, fact.element, problem.message()));
            }
        }
    }
    if branches.is_empty() {
        return Err(format!("{file}: the drawing has no open paths; draw one open path per branch, base to tip"));
    }
    let name_of: BTreeMap<&str, &str> = branches.iter().map(|(id, name, _)| (id.as_str(), name.as_str())).collect();
    let names: Vec<&str> = branches.iter().map(|(_, name, _)| name.as_str()).collect();
    let document_branches = branches
        .iter()
        .map(|(id, name, points)| {
            let fact = &facts.branches[id.as_str()];
            let parent = match &fact.data_parent {
                // data-parent may name the parent by label or by id.
                Some(parent) if names.contains(&parent.as_str()) => Some(parent.clone()),
                Some(parent) => Some(name_of.get(parent.as_str()).map_or(parent.clone(), |n| (*n).to_string())),
                None => {
                    fact.group_parent.as_deref().and_then(|parent_id| name_of.get(parent_id)).map(|n| (*n).to_string())
                }
            };
            TraceBranch {
                name: name.clone(),
                parent,
                attach_s: None,
                points: points.iter().map(|p| vec![p[0], p[1]]).collect(),
                preset: None,
            }
        })
        .collect();
    ignored.sort();
    let document = TraceDocument {
        format: None,
        format_version: None,
        source: None,
        image: None,
        size: None,
        origin: super::document::Origin::TopLeft,
        pixel_center: 0.5,
        units: None,
        branches: document_branches,
    };
    Ok(SvgTrace { document, ignored: ignored.into_iter().map(|(_, what)| what).collect() })
}

fn parse_xml<'input>(text: &'input str, file: &str) -> Result<usvg::roxmltree::Document<'input>, String> {
    // No entity resolver: an external entity is never fetched, only left undefined.
    let options = usvg::roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() };
    usvg::roxmltree::Document::parse_with_options(text, options)
        .map_err(|error| format!("{file}: not valid XML: {error}"))
}

/// Refuses a document nesting elements deeper than [`MAX_DEPTH`], by a linear scan of its tags
/// (comments, CDATA, processing instructions and the DOCTYPE skipped), before any parsing.
fn check_depth(text: &str) -> Result<(), String> {
    let bytes = text.as_bytes();
    let (mut depth, mut line, mut at) = (0usize, 1usize, 0usize);
    let skip_to = |from: usize, end: &str| text[from..].find(end).map_or(bytes.len(), |i| from + i + end.len());
    while at < bytes.len() {
        match bytes[at] {
            b'\n' => {
                line += 1;
                at += 1;
            }
            b'<' => {
                let rest = &text[at..];
                let end = if rest.starts_with("<!--") {
                    skip_to(at, "-->")
                } else if rest.starts_with("<![CDATA[") {
                    skip_to(at, "]]>")
                } else if rest.starts_with("<?") {
                    skip_to(at, "?>")
                } else if rest.starts_with("<!") {
                    // A DOCTYPE: its internal subset may hold '>' inside brackets.
                    let close = rest.find('[').filter(|&open| rest[..open].find('>').is_none());
                    match close {
                        Some(open) => text[at + open..].find("]").map_or(bytes.len(), |i| skip_to(at + open + i, ">")),
                        None => skip_to(at, ">"),
                    }
                } else {
                    // A tag: find its '>' outside quoted attribute values.
                    let mut quote = None;
                    let mut i = at + 1;
                    while i < bytes.len() {
                        match (quote, bytes[i]) {
                            (None, b'"' | b'\'') => quote = Some(bytes[i]),
                            (Some(q), c) if c == q => quote = None,
                            (None, b'>') => break,
                            _ => {}
                        }
                        i += 1;
                    }
                    if rest.starts_with("</") {
                        depth = depth.saturating_sub(1);
                    } else if bytes.get(i.saturating_sub(1)) != Some(&b'/') {
                        depth += 1;
                        if depth > MAX_DEPTH {
                            return Err(format!(
                                "elements are nested more than {MAX_DEPTH} deep (at line {line}); flatten the \
                                 groups (no drawing tool nests that deep)"
                            ));
                        }
                    }
                    i + 1
                };
                line += text[at..end.min(bytes.len())].matches('\n').count();
                at = end;
            }
            _ => at += 1,
        }
    }
    Ok(())
}

/// The text with an id naming its position written into every branch element that has none, or
/// `None` when every one has an id.
fn with_position_ids(xml: &usvg::roxmltree::Document, text: &str) -> Option<String> {
    let mut inserts: Vec<(usize, String)> = Vec::new();
    for (index, node) in branch_elements(xml).enumerate() {
        if node.attribute("id").is_some() {
            continue;
        }
        let start = node.range().start;
        let name_end = text[start + 1..]
            .find(|c: char| c.is_whitespace() || c == '/' || c == '>')
            .map_or(text.len(), |i| start + 1 + i);
        let line = xml.text_pos_at(start).row;
        inserts.push((name_end, format!(" id=\"{POSITION_ID_PREFIX}{}-line-{line}\"", index + 1)));
    }
    if inserts.is_empty() {
        return None;
    }
    let mut out = String::with_capacity(text.len() + inserts.len() * 32);
    let mut copied = 0;
    for (at, insert) in inserts {
        out.push_str(&text[copied..at]);
        out.push_str(&insert);
        copied = at;
    }
    out.push_str(&text[copied..]);
    Some(out)
}

/// The SVG elements that can be branches, in document order, outside `<defs>`, clip paths and
/// masks.
fn branch_elements<'a, 'input>(
    xml: &'a usvg::roxmltree::Document<'input>,
) -> impl Iterator<Item = usvg::roxmltree::Node<'a, 'input>> {
    drawn_elements(xml).filter(|node| BRANCH_ELEMENTS.contains(&node.tag_name().name()))
}

fn drawn_elements<'a, 'input>(
    xml: &'a usvg::roxmltree::Document<'input>,
) -> impl Iterator<Item = usvg::roxmltree::Node<'a, 'input>> {
    xml.descendants()
        .filter(|n| n.is_element() && n.tag_name().namespace() == Some(SVG_NAMESPACE))
        .filter(|node| !node.ancestors().any(|a| matches!(a.tag_name().name(), "defs" | "clipPath" | "mask")))
}

/// Canvas to painting pixels: the inverse of the image's transform, then its pixel scale.
struct Frame {
    inverse: usvg::Transform,
    scale: [f64; 2],
}

impl Frame {
    fn map(&self, transform: &usvg::Transform, x: f32, y: f32) -> kurbo::Point {
        let mut point = usvg::tiny_skia_path::Point::from_xy(x, y);
        transform.map_point(&mut point);
        self.inverse.map_point(&mut point);
        kurbo::Point::new(f64::from(point.x) * self.scale[0], f64::from(point.y) * self.scale[1])
    }
}

fn collect<'a>(group: &'a usvg::Group, images: &mut Vec<&'a usvg::Image>, paths: &mut Vec<&'a usvg::Path>) {
    for node in group.children() {
        match node {
            usvg::Node::Group(child) => collect(child, images, paths),
            usvg::Node::Path(path) => paths.push(path),
            usvg::Node::Image(image) => images.push(image),
            usvg::Node::Text(_) => {}
        }
    }
}

/// Why a path is not a branch.
enum Problem {
    Closed,
    Subpaths(usize),
    TooLong(String),
}

impl Problem {
    fn message(&self) -> String {
        match self {
            Self::Closed => "the path is closed; a branch trace is an open path from base to tip (--ignore-closed \
                             skips closed shapes)"
                .into(),
            Self::Subpaths(moves) => format!("the path has {moves} subpaths; draw one path per branch"),
            Self::TooLong(message) => message.clone(),
        }
    }
}

/// The path in painting pixels, flattened and taken every [`SPACING`] px (both ends kept); its
/// length is taken from `length_left`, and a path longer than that is refused before flattening
/// (by its control polygon, which is never shorter than the curve) or before resampling.
fn flatten(path: &usvg::Path, frame: &Frame, length_left: &mut f64) -> Result<Vec<Vec2>, Problem> {
    use usvg::tiny_skia_path::PathSegment;
    let transform = path.abs_transform();
    let mut bez = kurbo::BezPath::new();
    let mut moves = 0;
    for segment in path.data().segments() {
        match segment {
            PathSegment::MoveTo(p) => {
                moves += 1;
                bez.move_to(frame.map(&transform, p.x, p.y));
            }
            PathSegment::LineTo(p) => bez.line_to(frame.map(&transform, p.x, p.y)),
            PathSegment::QuadTo(a, p) => bez.quad_to(frame.map(&transform, a.x, a.y), frame.map(&transform, p.x, p.y)),
            PathSegment::CubicTo(a, b, p) => bez.curve_to(
                frame.map(&transform, a.x, a.y),
                frame.map(&transform, b.x, b.y),
                frame.map(&transform, p.x, p.y),
            ),
            PathSegment::Close => return Err(Problem::Closed),
        }
    }
    if moves != 1 {
        return Err(Problem::Subpaths(moves));
    }
    let too_long = |length: f64| {
        Problem::TooLong(format!(
            "the path is {length:.0} px long, over the {:.0} px left of the trace's length limit",
            *length_left
        ))
    };
    let polygon = control_polygon_length(&bez);
    // Flattening costs about sqrt(size / tolerance) points per curve: refuse what the trace could
    // not hold anyway, with room for control points well off the curve.
    if polygon.is_nan() || polygon > 4.0 * *length_left {
        return Err(too_long(polygon));
    }
    let mut polyline: Vec<Vec2> = Vec::new();
    kurbo::flatten(bez, TOLERANCE, |element| match element {
        kurbo::PathEl::MoveTo(p) | kurbo::PathEl::LineTo(p) => polyline.push([p.x, p.y]),
        _ => {}
    });
    let length: f64 = polyline.windows(2).map(|pair| super::spline::distance(pair[0], pair[1])).sum();
    if length.is_nan() || length > *length_left {
        return Err(too_long(length));
    }
    *length_left -= length;
    Ok(resample(&polyline))
}

/// Length of the path's control polygon: at least the length of its curves.
fn control_polygon_length(bez: &kurbo::BezPath) -> f64 {
    let mut length = 0.0;
    let mut last = kurbo::Point::ORIGIN;
    for element in bez.elements() {
        let (points, count) = match *element {
            kurbo::PathEl::MoveTo(p) => {
                last = p;
                continue;
            }
            kurbo::PathEl::LineTo(p) => ([p, p, p], 1),
            kurbo::PathEl::QuadTo(a, p) => ([a, p, p], 2),
            kurbo::PathEl::CurveTo(a, b, p) => ([a, b, p], 3),
            kurbo::PathEl::ClosePath => continue,
        };
        for &point in &points[..count] {
            length += last.distance(point);
            last = point;
        }
    }
    length
}

/// Points every [`SPACING`] px along a polyline, both ends kept.
fn resample(polyline: &[Vec2]) -> Vec<Vec2> {
    let Some(&first) = polyline.first() else { return Vec::new() };
    let mut out = vec![first];
    // Arc length walked since the last point taken.
    let mut since = 0.0;
    for pair in polyline.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let length = super::spline::distance(a, b);
        let mut at = SPACING - since;
        while at <= length + 1e-9 {
            let t = (at / length).min(1.0);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            at += SPACING;
        }
        since = length - (at - SPACING);
    }
    let last = polyline[polyline.len() - 1];
    if out.last().is_some_and(|&p| super::spline::distance(p, last) > 0.25) {
        out.push(last);
    } else if out.len() > 1 {
        let end = out.len() - 1;
        out[end] = last;
    }
    out
}

/// What the XML says about one branch element.
struct Fact {
    /// The branch name: label, else id, else `path-N-line-L`.
    name: String,
    /// The element as a person finds it: `<path id="b"> on line 12`.
    element: String,
    line: usize,
    /// Distinct points of the element's own geometry (2 meaning "two or more").
    distinct_points: usize,
    data_parent: Option<String>,
    /// Id of the parent path by group nesting.
    group_parent: Option<String>,
}

/// The branch elements by id, and the shapes skipped with `ignore_closed` (line, description).
struct Facts {
    branches: BTreeMap<String, Fact>,
    skipped: Vec<(usize, String)>,
}

const BRANCH_ELEMENTS: [&str; 3] = ["path", "line", "polyline"];
const CLOSED_ELEMENTS: [&str; 4] = ["rect", "circle", "ellipse", "polygon"];

/// `<tag id="x"> on line L`, or `<tag> on line L` without an id of the file's own.
fn describe(xml: &usvg::roxmltree::Document, node: &usvg::roxmltree::Node) -> (String, usize) {
    let line = xml.text_pos_at(node.range().start).row as usize;
    let tag = node.tag_name().name();
    let element = match node.attribute("id").filter(|id| !id.starts_with(POSITION_ID_PREFIX)) {
        Some(id) => format!("<{tag} id={id:?}> on line {line}"),
        None => format!("<{tag}> on line {line}"),
    };
    (element, line)
}

fn xml_facts(xml: &usvg::roxmltree::Document, file: &str, options: SvgOptions) -> Result<Facts, String> {
    let mut facts = Facts { branches: BTreeMap::new(), skipped: Vec::new() };
    for node in drawn_elements(xml) {
        let tag = node.tag_name().name();
        let (element, line) = describe(xml, &node);
        if CLOSED_ELEMENTS.contains(&tag) || tag == "text" {
            if options.ignore_closed {
                facts.skipped.push((line, element));
                continue;
            }
            let what = if tag == "text" { "text, not a branch" } else { "a closed shape" };
            return Err(format!(
                "{file}: {element} is {what}; draw each branch as an open path from base to tip, or pass \
                 --ignore-closed (setting ignore_closed) to skip closed shapes and text"
            ));
        }
        if !BRANCH_ELEMENTS.contains(&tag) {
            continue;
        }
        let Some(id) = node.attribute("id") else {
            return Err(format!("{file}: {element} has no id after naming by position (an internal error)"));
        };
        // Inkscape's label, Affinity's layer name, Illustrator's original layer name, in that order.
        let label = node
            .attribute((INKSCAPE_NAMESPACE, "label"))
            .or_else(|| node.attribute((SERIF_NAMESPACE, "id")))
            .or_else(|| node.attribute("data-name"))
            .map(str::to_owned);
        let name = label
            .unwrap_or_else(|| id.strip_prefix(POSITION_ID_PREFIX).map_or(id.to_string(), |p| format!("{tag}-{p}")));
        // Group nesting: the first branch element directly inside the nearest enclosing group
        // that does not start with this one.
        let mut group_parent = None;
        for ancestor in node.ancestors().skip(1).filter(|a| a.tag_name().name() == "g") {
            let first = ancestor.children().find(|c| c.is_element() && BRANCH_ELEMENTS.contains(&c.tag_name().name()));
            match first {
                Some(first) if first != node => {
                    group_parent = first.attribute("id").map(str::to_owned);
                    break;
                }
                _ => {}
            }
        }
        facts.branches.insert(
            id.to_string(),
            Fact {
                name,
                element,
                line,
                distinct_points: distinct_points(&node),
                data_parent: node.attribute("data-parent").map(str::to_owned),
                group_parent,
            },
        );
    }
    Ok(facts)
}

/// How many distinct points a `<path>`, `<line>` or `<polyline>` has, counting to 2.
fn distinct_points(node: &usvg::roxmltree::Node) -> usize {
    let points: Vec<(f64, f64)> = match node.tag_name().name() {
        "path" => kurbo::BezPath::from_svg(node.attribute("d").unwrap_or(""))
            .map(|path| path.elements().iter().filter_map(|element| element.end_point()).map(|p| (p.x, p.y)).collect())
            .unwrap_or_default(),
        "line" => {
            let value = |name: &str| node.attribute(name).and_then(|v| v.trim().parse::<f64>().ok()).unwrap_or(0.0);
            vec![(value("x1"), value("y1")), (value("x2"), value("y2"))]
        }
        _ => {
            let numbers: Vec<f64> = node
                .attribute("points")
                .unwrap_or("")
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter_map(|v| v.parse().ok())
                .collect();
            numbers.chunks_exact(2).map(|pair| (pair[0], pair[1])).collect()
        }
    };
    match points.first() {
        None => 0,
        Some(&first) => 1 + usize::from(points.iter().any(|&p| p != first)),
    }
}

/// A PNG signature and IHDR chunk saying `size`: enough for usvg to place an `<image>` on the
/// painting's pixel grid without reading the linked file.
fn png_header(size: [u32; 2]) -> Vec<u8> {
    let mut bytes = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut chunk = Vec::new();
    chunk.extend_from_slice(b"IHDR");
    chunk.extend_from_slice(&size[0].max(1).to_be_bytes());
    chunk.extend_from_slice(&size[1].max(1).to_be_bytes());
    chunk.extend_from_slice(&[8, 6, 0, 0, 0]);
    bytes.extend_from_slice(&13u32.to_be_bytes());
    bytes.extend_from_slice(&chunk);
    bytes.extend_from_slice(&crc32(&chunk).to_be_bytes());
    bytes
}

/// CRC-32 (IEEE) of a PNG chunk's type and data.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &byte in bytes {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(svg: &str) -> Result<TraceDocument, String> {
        read_svg(svg.as_bytes(), "t.svg", [200, 100])
    }

    #[test]
    fn relative_commands_and_group_transforms_are_resolved() {
        let document = read(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100">
                 <g transform="translate(10, 20)"><path id="main" d="M 0 0 l 50 0 l 0 30"/></g></svg>"#,
        )
        .expect("valid");
        let points = &document.branches[0].points;
        assert_eq!(points[0], vec![10.0, 20.0]);
        let last = points.last().expect("points");
        assert!((last[0] - 60.0).abs() < 1e-4 && (last[1] - 50.0).abs() < 1e-4, "{last:?}");
        assert_eq!(points.len(), 81);
    }

    #[test]
    fn names_and_parents_come_from_labels_nesting_and_data_parent() {
        let document = read(
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" width="200" height="100">
                 <g><path id="p1" inkscape:label="trunk" d="M 10 90 L 10 10"/>
                    <g><path id="p2" inkscape:label="arm" d="M 10 50 L 60 20"/>
                       <path id="p3" d="M 30 40 L 40 10"/></g>
                    <path id="p4" data-parent="arm" d="M 20 45 C 25 30 30 30 35 25"/></g></svg>"#,
        )
        .expect("valid");
        let by_name: BTreeMap<&str, Option<&str>> =
            document.branches.iter().map(|b| (b.name.as_str(), b.parent.as_deref())).collect();
        assert_eq!(by_name["trunk"], None);
        assert_eq!(by_name["arm"], Some("trunk"));
        assert_eq!(by_name["p3"], Some("arm"));
        assert_eq!(by_name["p4"], Some("arm"));
    }

    /// The quadratic Bezier a, b, c at t.
    fn quadratic(a: Vec2, b: Vec2, c: Vec2, t: f64) -> Vec2 {
        let u = 1.0 - t;
        [u * u * a[0] + 2.0 * u * t * b[0] + t * t * c[0], u * u * a[1] + 2.0 * u * t * b[1] + t * t * c[1]]
    }

    /// Distance from `point` to the nearest of many points on the curve `at`.
    fn distance_to(point: &[f64], at: impl Fn(f64) -> Vec2) -> f64 {
        (0..=4000)
            .map(|i| super::super::spline::distance([point[0], point[1]], at(f64::from(i) / 4000.0)))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn absolute_and_relative_quadratics_are_flattened_onto_the_curve() {
        // Q, then a relative q and a smooth T continuing it (reflected control point).
        let document = read(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100">
                 <path id="q" d="M 10 90 Q 60 10 110 90 q 20 -20 40 0 T 190 90"/></svg>"#,
        )
        .expect("valid");
        let points = &document.branches[0].points;
        let pieces: [(Vec2, Vec2, Vec2); 3] = [
            ([10.0, 90.0], [60.0, 10.0], [110.0, 90.0]),
            ([110.0, 90.0], [130.0, 70.0], [150.0, 90.0]),
            ([150.0, 90.0], [170.0, 110.0], [190.0, 90.0]),
        ];
        for point in points {
            let nearest = pieces
                .iter()
                .map(|&(a, b, c)| distance_to(point, |t| quadratic(a, b, c, t)))
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.03, "{point:?} is {nearest} px off the curve");
        }
        assert_eq!(points[0], vec![10.0, 90.0]);
        let last = points.last().expect("points");
        assert!((last[0] - 190.0).abs() < 1e-4 && (last[1] - 90.0).abs() < 1e-4, "{last:?}");
        // Points every pixel of arc length: the third piece (dipping down) is covered too.
        assert!(points.iter().any(|p| p[1] > 95.0), "the T piece is missing");
    }

    #[test]
    fn affinity_and_illustrator_layer_names_name_the_branch() {
        let document = read(
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:serif="http://www.serif.com/" width="200" height="100">
                 <path id="_x31_" data-name="1 trunk" d="M 10 90 L 10 10"/>
                 <path id="p2" serif:id="left arm" data-parent="_x31_" d="M 10 50 L 60 20"/></svg>"#,
        )
        .expect("valid");
        let names: Vec<(&str, Option<&str>)> =
            document.branches.iter().map(|b| (b.name.as_str(), b.parent.as_deref())).collect();
        assert_eq!(names, [("1 trunk", None), ("left arm", Some("1 trunk"))]);
    }

    #[test]
    fn the_painting_image_defines_the_pixel_frame() {
        // The painting is placed at (100, 50) and drawn at half size: a path at the image's
        // (100 + 25, 50 + 10) is painting pixel (50, 20).
        let document = read(
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" width="400" height="300">
                 <image xlink:href="part.png" x="100" y="50" width="100" height="50"/>
                 <path id="b" d="M 125 60 L 150 60"/></svg>"#,
        )
        .expect("valid");
        let first = &document.branches[0].points[0];
        assert!((first[0] - 50.0).abs() < 1e-3 && (first[1] - 20.0).abs() < 1e-3, "{first:?}");
    }

    #[test]
    fn unsupported_shapes_are_refused_naming_the_element_and_its_line() {
        for (svg, expected) in [
            (
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"9\" height=\"9\">\n<rect id=\"r\" width=\"3\" height=\"3\"/></svg>",
                "<rect id=\"r\"> on line 2 is a closed shape",
            ),
            (
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><path id="c" d="M 1 1 L 5 5 Z"/></svg>"#,
                "branch \"c\" (<path id=\"c\"> on line 1): the path is closed",
            ),
            (
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><path id="m" d="M 1 1 L 5 5 M 6 6 L 7 7"/></svg>"#,
                "(<path id=\"m\"> on line 1): the path has 2 subpaths",
            ),
            (
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"9\" height=\"9\">\n\n<text>hi</text></svg>",
                "<text> on line 3 is text, not a branch",
            ),
            (
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><path id="e" d=""/><path id="ok" d="M 1 1 L 5 5"/></svg>"#,
                "\"e\" (<path id=\"e\"> on line 1) is empty or a single point",
            ),
            (
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><path id="ok" d="M 1 1 L 5 5"/><path id="dot" d="m 3 3"/></svg>"#,
                "\"dot\" (<path id=\"dot\"> on line 1) is empty or a single point",
            ),
            ("<svg", "not valid XML"),
        ] {
            let error = read(svg).expect_err(svg);
            assert!(error.contains(expected), "{svg}: {error}");
        }
        // A zero-length line reaches the trace as one point, which validation refuses.
        let line = read_svg(
            br#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><line id="l" x1="2" y1="2" x2="2" y2="2"/></svg>"#,
            "t.svg",
            [9, 9],
        )
        .expect("parses");
        let error =
            super::super::document::Trace::validate(&line, super::super::document::TraceSource::Svg, "t.svg", [9, 9])
                .expect_err("no length");
        assert!(error.contains("\"l\" has 1 point(s) but no length"), "{error}");
    }

    #[test]
    fn a_path_without_an_id_is_named_by_its_position_and_line() {
        let document = read(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"200\" height=\"100\">\n\
             <path id=\"trunk\" d=\"M 10 90 L 10 10\"/>\n\
             <g><path d=\"M 10 50 L 60 20\"/>\n\
             <polyline points=\"30 40 40 10\"/></g></svg>",
        )
        .expect("valid");
        let names: Vec<(&str, Option<&str>)> =
            document.branches.iter().map(|b| (b.name.as_str(), b.parent.as_deref())).collect();
        assert_eq!(names, [("trunk", None), ("path-2-line-3", None), ("polyline-3-line-4", Some("path-2-line-3"))]);
        assert_eq!(document.branches[1].points[0], vec![10.0, 50.0]);
    }

    /// Illustrator's header: a DOCTYPE with an internal subset defining the namespace and style
    /// entities used in the document.
    const ILLUSTRATOR_HEAD: &str = r#"<?xml version="1.0" encoding="utf-8"?>
<!-- Generator: Adobe Illustrator 27.0.0, SVG Export Plug-In . SVG Version: 6.00 Build 0)  -->
<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd" [
	<!ENTITY ns_svg "http://www.w3.org/2000/svg">
	<!ENTITY ns_xlink "http://www.w3.org/1999/xlink">
	<!ENTITY st0 "fill:none;stroke:#000000;stroke-miterlimit:10;">
]>"#;

    #[test]
    fn a_doctype_with_an_internal_subset_is_read_and_its_entities_expanded() {
        let svg = format!(
            r#"{ILLUSTRATOR_HEAD}
<svg version="1.1" xmlns="&ns_svg;" xmlns:xlink="&ns_xlink;" width="200" height="100">
<path style="&st0;" d="M 10 90 L 10 10"/>
<path id="arm" style="&st0;" d="M 10 50 L 60 20"/>
</svg>"#
        );
        let document = read(&svg).expect("Illustrator's DOCTYPE is accepted");
        let names: Vec<&str> = document.branches.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["path-1-line-9", "arm"]);
    }

    #[test]
    fn an_external_entity_is_never_fetched_and_using_it_is_an_error() {
        // Nothing listens on port 9 of this machine's loopback; a fetch would be the only way
        // for the entity to get a value, and the read must fail without one.
        let svg = r#"<?xml version="1.0"?>
<!DOCTYPE svg [ <!ENTITY outside SYSTEM "http://127.0.0.1:9/secret.txt"> ]>
<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><path id="p" data-name="&outside;" d="M 1 1 L 5 5"/></svg>"#;
        let error = read(svg).expect_err("an undefined external entity");
        assert!(error.contains("not valid XML") && error.contains("outside"), "{error}");
    }

    #[test]
    fn closed_shapes_and_text_are_skipped_and_listed_with_ignore_closed() {
        let svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"200\" height=\"100\">\n\
                   <rect id=\"frame\" width=\"200\" height=\"100\"/>\n\
                   <path id=\"main\" d=\"M 10 90 L 10 10\"/>\n\
                   <path id=\"leaf\" d=\"M 20 20 L 30 20 L 25 10 Z\"/>\n\
                   <circle cx=\"50\" cy=\"50\" r=\"5\"/><text x=\"1\" y=\"9\">note</text></svg>";
        assert!(read(svg).expect_err("refused by default").contains("--ignore-closed"));
        let read =
            read_svg_with(svg.as_bytes(), "t.svg", [200, 100], SvgOptions { ignore_closed: true }).expect("skipped");
        let names: Vec<&str> = read.document.branches.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["main"]);
        assert_eq!(
            read.ignored,
            [
                "<rect id=\"frame\"> on line 2",
                "<path id=\"leaf\"> on line 4 (a closed path)",
                "<circle> on line 5",
                "<text> on line 5"
            ]
        );
    }

    #[test]
    fn nesting_deeper_than_the_limit_is_refused_before_parsing_saying_so() {
        let nested = |depth: usize| {
            format!(
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"9\" height=\"9\">{}<path id=\"p\" d=\"M 1 1 L 5 5\"/>{}</svg>",
                "<g>".repeat(depth),
                "</g>".repeat(depth)
            )
        };
        // The root counts as one level.
        assert!(read(&nested(MAX_DEPTH - 1)).is_ok());
        for depth in [MAX_DEPTH, 200_000] {
            let error = read(&nested(depth)).expect_err("too deep");
            assert!(error.contains(&format!("nested more than {MAX_DEPTH} deep")), "{error}");
        }
        // Comments and attribute values holding ">" or "/>" are not tags.
        let tricky = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"9\" height=\"9\"><!-- {} --><path id=\"p\" data-x=\"a>b/>c\" d=\"M 1 1 L 5 5\"/></svg>",
            "<g>".repeat(MAX_DEPTH + 5)
        );
        if let Err(error) = read(&tricky) {
            panic!("{error}");
        }
    }
}
