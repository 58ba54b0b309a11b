home: {lat: 47.2, lon: -210.8, alt: 500}
