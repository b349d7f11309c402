"""
Make a colcon install usable from the venv without sourcing a setup script.

Writes ``gantry_ws.pth`` into the venv's site-packages, listing each package's install
``site-packages`` (what ``install/setup.sh`` would put on PYTHONPATH), and links the
named command-line tools from ``install/<pkg>/lib/<pkg>/`` into ``<venv>/bin``.

Usage: python tools/link_install.py INSTALL VENV PKG... -- TOOL...
"""

import sys
import sysconfig
from pathlib import Path


def main(argv: list[str]) -> int:
    """Write the .pth file and the tool links."""
    if '--' not in argv or len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    split = argv.index('--')
    install, venv, *packages = argv[:split]
    tools = argv[split + 1:]
    install_dir = Path(install).resolve()
    purelib = Path(sysconfig.get_paths()['purelib'])
    rel = purelib.relative_to(Path(sys.prefix))
    paths = []
    for pkg in packages:
        site = install_dir / pkg / rel
        if not site.is_dir():
            print(f'error: {site} is missing; did colcon build {pkg}?', file=sys.stderr)
            return 1
        paths.append(str(site))
    (purelib / 'gantry_ws.pth').write_text('\n'.join(paths) + '\n')
    bin_dir = Path(venv).resolve() / 'bin'
    for tool in tools:
        found = [install_dir / pkg / 'lib' / pkg / tool for pkg in packages]
        found = [p for p in found if p.is_file()]
        if len(found) != 1:
            print(f'error: tool {tool} found {len(found)} times in {install_dir}',
                  file=sys.stderr)
            return 1
        link = bin_dir / tool
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(found[0])
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
