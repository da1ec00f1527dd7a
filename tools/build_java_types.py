#!/usr/bin/env python3
"""Build a Java jar of the project's LCM types, so that LCM's ``lcm-spy`` decodes our channels.

Steps: ``lcm-gen -j`` on ``lcmtypes/*.lcm``, ``javac -cp lcm.jar`` (the jar the lcm
wheel ships under ``site-packages/share/java/``), ``jar cf``. Then::

    CLASSPATH=build/java/lexlcm_types.jar xvfb-run -a lcm-spy --lcm-url='udpm://...'

(``lcm-spy`` is a Swing window: it needs a display, real or Xvfb.)

``--check`` verifies the jar headless: a small Java class, run with
``-Djava.awt.headless=true``, builds ``lcm.spy.LCMTypeDatabase`` - the very
class lcm-spy uses to find types: it scans the class path for classes with an
``LCM_FINGERPRINT`` - and, for a payload of every project type encoded by
Python, looks the class up by the payload's first 8 bytes, decodes the payload
with it and prints every field (:func:`lexlcm.tools.msgtypes.field_lines`
format). Each type must resolve to ``lexlcm.msgs.<name>`` and every field must
equal Python's decoding.

Usage::

    python tools/build_java_types.py                 # build build/java/lexlcm_types.jar
    python tools/build_java_types.py --check         # build, then the headless check
    python tools/build_java_types.py --out X.jar --check
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
LCM_DIR = REPO / "lcmtypes"
DEFAULT_JAR = REPO / "build" / "java" / "lexlcm_types.jar"
sys.path.insert(0, str(REPO))  # run as a script from a checkout

from lexlcm.bus.transport import decode_exact  # noqa: E402
from lexlcm.tools.msgtypes import field_lines, type_registry  # noqa: E402


class BuildError(RuntimeError):
    """A tool is missing or a build step failed."""


def lcm_jar() -> Path:
    """The ``lcm.jar`` shipped in the lcm wheel (``site-packages/share/java/lcm.jar``)."""
    import lcm

    jar = Path(lcm.__file__).resolve().parent.parent / "share" / "java" / "lcm.jar"
    if not jar.exists():
        raise BuildError(f"{jar} not found: is the lcm wheel installed?")
    return jar


def find_tool(name: str) -> str:
    """A JDK tool (``javac``, ``jar``, ``java``) on PATH."""
    found = shutil.which(name)
    if found is None:
        raise BuildError(f"{name} not found on PATH (install a JDK, e.g. openjdk-17-jdk-headless)")
    return found


def find_lcm_gen() -> str:
    beside = Path(sys.executable).parent / "lcm-gen"
    if beside.exists():
        return str(beside)
    found = shutil.which("lcm-gen")
    if found is None:
        raise BuildError("lcm-gen not found (pip install lcm)")
    return found


def _run(cmd: list[str], what: str, **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if proc.returncode != 0:
        raise BuildError(f"{what} failed ({proc.returncode}): {' '.join(cmd)}\n"
                         f"{proc.stdout}{proc.stderr}")
    return proc


def build_jar(out: Path = DEFAULT_JAR, *, lcm_dir: Path = LCM_DIR,
              lcm_gen: str | None = None) -> Path:
    """Generate, compile and package the Java classes of every ``.lcm`` file of ``lcm_dir``.

    Returns:
        The jar written (``out``).

    Raises:
        BuildError: a tool is missing or a step failed.
    """
    sources = sorted(Path(lcm_dir).glob("*.lcm"))
    if not sources:
        raise BuildError(f"no .lcm files in {lcm_dir}")
    javac, jar = find_tool("javac"), find_tool("jar")
    with tempfile.TemporaryDirectory(prefix="lexlcm_java_") as tmp:
        src, classes = Path(tmp) / "src", Path(tmp) / "classes"
        src.mkdir()
        classes.mkdir()
        _run([lcm_gen or find_lcm_gen(), "-j", "--jpath", str(src), *map(str, sources)],
             "lcm-gen -j")
        java_files = sorted(str(p) for p in src.rglob("*.java"))
        _run([javac, "-encoding", "UTF-8", "-nowarn", "-cp", str(lcm_jar()), "-d", str(classes),
              *java_files], "javac")
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.exists():
            out.unlink()
        _run([jar, "cf", str(out), "-C", str(classes), "."], "jar cf")
    return out


# ---------------------------------------------------------------------- headless check

TYPE_CHECK_JAVA = r"""
import java.io.FileDescriptor;
import java.io.FileOutputStream;
import java.io.PrintStream;
import java.lang.reflect.Array;
import java.lang.reflect.Field;
import java.lang.reflect.Modifier;
import java.nio.ByteBuffer;
import java.nio.file.Files;
import java.nio.file.Paths;

/** Resolves payloads by fingerprint with lcm-spy's own type database and prints their fields. */
public class TypeCheck {
    static PrintStream out;

    public static void main(String[] args) throws Exception {
        out = new PrintStream(new FileOutputStream(FileDescriptor.out), true, "UTF-8");
        lcm.spy.LCMTypeDatabase db = new lcm.spy.LCMTypeDatabase();
        for (String file : args) {
            byte[] data = Files.readAllBytes(Paths.get(file));
            long fingerprint = ByteBuffer.wrap(data, 0, 8).getLong();  // big-endian, as on the wire
            Class<?> cls = db.getClassByFingerprint(fingerprint);
            out.println("TYPE\t" + file + "\t" + (cls == null ? "-" : cls.getName()));
            if (cls == null)
                continue;
            Object msg = cls.getConstructor(byte[].class).newInstance((Object) data);
            printFields(file, "", msg);
        }
    }

    static void printFields(String file, String prefix, Object msg) throws Exception {
        for (Field f : msg.getClass().getFields()) {
            if (!Modifier.isStatic(f.getModifiers()))
                printValue(file, prefix + f.getName(), f.get(msg));
        }
    }

    static void printValue(String file, String path, Object v) throws Exception {
        String text;
        if (v instanceof byte[]) {
            byte[] b = (byte[]) v;
            long h = 0xcbf29ce484222325L;  // FNV-1a 64, as lexlcm.tools.msgtypes.fnv1a64
            for (byte x : b) { h ^= (x & 0xff); h *= 0x100000001b3L; }
            text = "len=" + b.length + " fnv1a64=" + String.format("%016x", h);
        } else if (v != null && v.getClass().isArray()) {
            for (int i = 0; i < Array.getLength(v); i++)
                printValue(file, path + "[" + i + "]", Array.get(v, i));
            return;
        } else if (v instanceof Double) {
            text = String.format("%016x", Double.doubleToRawLongBits((Double) v));
        } else if (v instanceof Float) {
            text = String.format("%08x", Float.floatToRawIntBits((Float) v));
        } else if (v instanceof Boolean) {
            text = ((Boolean) v) ? "1" : "0";
        } else if (v instanceof lcm.lcm.LCMEncodable) {
            printFields(file, path + ".", v);
            return;
        } else {
            text = String.valueOf(v);
        }
        out.println("FIELD\t" + file + "\t" + path + "=" + text);
    }
}
"""


def headless_check(jar: Path) -> tuple[list[str], dict[str, int]]:
    """Run the headless Java check of ``jar`` on one Python-encoded payload of every type.

    Returns:
        ``(problems, counts)``: one line per disagreement; ``counts`` has the
        number of types lcm-spy's database found (``found``), of payloads
        resolved to the right class (``resolved``) and of fields compared.

    Raises:
        BuildError: a tool is missing or a step failed.
    """
    from lexlcm.tools.traffic import sample_message

    javac, java = find_tool("javac"), find_tool("java")
    classpath = os.pathsep.join([str(lcm_jar()), str(jar)])
    infos = list(type_registry().values())
    with tempfile.TemporaryDirectory(prefix="lexlcm_java_check_") as tmp:
        tmp_path = Path(tmp)
        (tmp_path / "TypeCheck.java").write_text(TYPE_CHECK_JAVA)
        _run([javac, "-encoding", "UTF-8", "-cp", classpath, "-d", tmp, str(tmp_path / "TypeCheck.java")],
             "javac TypeCheck.java")
        payloads: dict[str, bytes] = {}
        for i, info in enumerate(infos):
            path = tmp_path / f"{info.name}.bin"
            payloads[str(path)] = sample_message(info.msg_type, i + 1, seq_start=1000).encode()
            path.write_bytes(payloads[str(path)])
        env = dict(os.environ)
        env.pop("CLASSPATH", None)  # LCMTypeDatabase also scans $CLASSPATH: only our -cp counts
        proc = _run([java, "-Djava.awt.headless=true", "-cp", os.pathsep.join([classpath, tmp]),
                     "TypeCheck", *payloads], "java TypeCheck", env=env)
    found = re.search(r"Found (\d+) LCM types", proc.stdout)
    resolved: dict[str, str] = {}
    fields: dict[str, dict[str, str]] = {}
    for line in proc.stdout.splitlines():
        parts = line.split("\t")
        if parts[0] == "TYPE" and len(parts) == 3:
            resolved[parts[1]] = parts[2]
        elif parts[0] == "FIELD" and len(parts) >= 3:
            path, _, value = "\t".join(parts[2:]).partition("=")
            fields.setdefault(parts[1], {})[path] = value
    problems: list[str] = []
    counts = {"found": int(found.group(1)) if found else 0, "resolved": 0, "fields": 0}
    if counts["found"] < len(infos):
        problems.append(f"lcm-spy's LCMTypeDatabase found {counts['found']} LCM types, "
                        f"expected at least our {len(infos)}")
    for info, (file, payload) in zip(infos, payloads.items()):
        want_class = f"lexlcm.msgs.{info.name}"
        got_class = resolved.get(file)
        if got_class != want_class:
            problems.append(f"{info.name} (fingerprint {info.fingerprint.hex()}): resolved to "
                            f"{got_class!r}, expected {want_class!r}")
            continue
        counts["resolved"] += 1
        expected = field_lines(decode_exact(info.msg_type, payload))
        got = fields.get(file, {})
        for path in sorted(set(expected) | set(got)):
            if expected.get(path) != got.get(path):
                problems.append(f"{info.name}.{path}: Python {expected.get(path)!r}, "
                                f"Java {got.get(path)!r}")
        counts["fields"] += len(expected)
    return problems, counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_JAR,
                        help=f"jar to write (default: {DEFAULT_JAR.relative_to(REPO)})")
    parser.add_argument("--lcm-dir", type=Path, default=LCM_DIR, help="directory of .lcm files")
    parser.add_argument("--lcm-gen", default=None, help="lcm-gen executable")
    parser.add_argument("--check", action="store_true",
                        help="after building, resolve and decode every type headless with "
                             "lcm-spy's LCMTypeDatabase")
    args = parser.parse_args(argv)
    try:
        jar = build_jar(args.out, lcm_dir=args.lcm_dir, lcm_gen=args.lcm_gen)
        print(f"build_java_types: wrote {jar}")
        if not args.check:
            print(f"run lcm-spy with: CLASSPATH={jar} lcm-spy (needs a display, e.g. xvfb-run -a)")
            return 0
        problems, counts = headless_check(jar)
    except BuildError as e:
        print(f"build_java_types: {e}", file=sys.stderr)
        return 2
    for line in problems:
        print(f"MISMATCH {line}")
    print(f"build_java_types: LCMTypeDatabase found {counts['found']} types; "
          f"{counts['resolved']} of {len(type_registry())} resolved by fingerprint, "
          f"{counts['fields']} fields compared, {len(problems)} mismatches")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
